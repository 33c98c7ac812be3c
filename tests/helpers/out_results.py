"""A small MatchResult (an 8 x 12 mask, three instance records of every decision) for OUT's file tests."""

import numpy as np

from datagen.stages.types import InstanceRecord, MatchResult

H, W = 8, 12


def result(moving=True) -> MatchResult:
    mask = np.zeros((H, W), bool)
    if moving:
        mask[2:5, 3:7] = True
    records = (
        InstanceRecord(1001, "car", 1.0, 12, 10, 0.8, (1001, 0.91234567), None, 0.75, "moving", 8, 0.7, None),
        InstanceRecord(1002, "car", 1.0, 30, 3, None, None, (1005, 0.5), None, "undecided"),
        InstanceRecord(2001, "pedestrian", 0.5, 9, 9, 0.1, None, None, 0.1, "static", 1),
    )
    return MatchResult(mask=mask, records=records if moving else ())
