"""The run summary: counters by decision, seconds per frame, failures and skips in OUT/summary.json."""

import numpy as np
import pytest

from datagen.out import names
from datagen.out import summary as rs
from datagen.stages.types import InstanceRecord, MatchResult


def frame(*decisions: str) -> MatchResult:
    """A match result with one instance per decision (only decisions are counted)."""
    records = tuple(InstanceRecord(i, "car", 1.0, 10, 10, 0.5, None, None, 0.5, d) for i, d in enumerate(decisions, 1))
    return MatchResult(mask=np.zeros((8, 12), bool), records=records)


def test_summary(tmp_path):
    s = rs.RunSummary()
    s.add_frame(frame("moving", "undecided", "static"))
    s.add_frame(frame())
    s.add_seconds("instances", 0.5)
    s.add_seconds("instances", 0.25)
    s.failures.append(rs.FrameProblem("07", 3, "depth", "boom"))
    s.skipped.append(rs.FrameProblem("07", 9, "neighbours", "no neighbour"))
    assert rs.write_summary(tmp_path, s) == names.summary_path(tmp_path)
    doc = rs.read_summary(tmp_path)
    assert (doc["frames"], doc["instances"], doc["accepted"], doc["static"], doc["undecided"]) == (2, 3, 1, 1, 1)
    assert doc["stage_seconds"] == {"instances": 0.75} and doc["stage_seconds_per_frame"] == {"instances": 0.375}
    assert doc["failures"] == [{"sequence": "07", "frame_id": 3, "stage": "depth", "error": "boom"}]
    assert doc["skipped"][0]["stage"] == "neighbours"
    assert (doc["schema_version"], doc["layout_version"]) == (rs.SUMMARY_SCHEMA_VERSION, names.LAYOUT_VERSION)


def test_read_summary_refuses_another_schema(tmp_path):
    names.summary_path(tmp_path).write_text('{"schema_version": 99}')
    with pytest.raises(ValueError, match="schema version"):
        rs.read_summary(tmp_path)
