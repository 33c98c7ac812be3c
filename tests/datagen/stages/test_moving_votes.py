"""The vote of the moving stage: 2 of 3, validity, evidence."""

import numpy as np

from datagen.stages.moving_votes import combine_votes

T, F = True, False


def maps(*rows):
    return tuple(np.array(r, bool).reshape(1, -1) for r in rows)


def test_two_of_three_votes_and_evidence():
    # columns: all hold | two hold | one holds | two hold, one invalid | one holds, two invalid
    crit = maps([T, T, T, T, T], [T, T, F, T, F], [T, F, F, F, F])
    valid = maps([T, T, T, T, T], [T, T, T, T, F], [T, T, T, F, F])
    moving, evidence = combine_votes(crit, valid, min_votes=2, min_valid=2)
    assert moving[0].tolist() == [T, T, F, T, F]
    assert evidence[0].tolist() == [T, T, T, T, F]


def test_invalid_criteria_never_vote():
    crit = maps([T, T], [T, T], [T, T])
    valid = maps([F, T], [F, F], [F, F])
    moving, evidence = combine_votes(crit, valid, min_votes=2, min_valid=2)
    assert not moving.any() and not evidence.any()


def test_min_valid_one_decides_on_the_single_valid_criterion():
    crit = maps([T, F, T], [F, F, F], [F, F, F])
    valid = maps([T, T, T], [F, F, T], [F, F, T])
    moving, evidence = combine_votes(crit, valid, min_votes=2, min_valid=1)
    assert moving[0].tolist() == [T, F, F]  # 1 of 1 | 0 of 1 | 1 of 3
    assert evidence.all()


def test_pooled_vote_leaves_small_instances_undecided():
    from datagen.config import load_pipeline_config
    from datagen.stages.moving_votes import pool_instances
    from datagen.stages.types import Instances

    h, w = 6, 10
    big, small = np.zeros((h, w), bool), np.zeros((h, w), bool)
    big[:, :6] = True  # 36 pixels
    small[:2, 7:] = True  # 6 pixels
    inst = Instances(np.stack([big, small]), ("car", "car"), np.ones(2, np.float32), np.array([1, 2]))
    ones = np.ones((h, w), bool)
    values = (np.ones((h, w)), np.ones((h, w)), np.ones((h, w)))  # every criterion holds everywhere
    cfg = load_pipeline_config(None, ["moving.pooling=instance", "moving.pool_min_instance_pixels=10"]).moving
    moving, evidence = pool_instances(~ones, ~ones, values, (ones, ones, ones), inst, (0.5, 0.5, 0.5), cfg)
    assert moving[big].all() and evidence[big].all()
    assert not moving[small].any() and not evidence[small].any()
    off = load_pipeline_config(None, ["moving.pooling=instance"]).moving
    moving, evidence = pool_instances(~ones, ~ones, values, (ones, ones, ones), inst, (0.5, 0.5, 0.5), off)
    assert moving[small].all() and evidence[small].all()
