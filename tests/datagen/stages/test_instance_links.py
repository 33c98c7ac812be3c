"""Links between two frames' instances: IoU, the best same-class match, tracks."""

import numpy as np
import pytest
from helpers.instance_masks import H, W, box, instances

from datagen.stages.instance_links import best_matches, iou_matrix, linked_matches


def test_iou_matrix_matches_brute_force():
    rng = np.random.default_rng(0)
    a = rng.random((4, H, W)) < 0.3
    b = rng.random((5, H, W)) < 0.5
    b[0] = False
    got = iou_matrix(a, b)
    for i in range(4):
        for j in range(5):
            union = (a[i] | b[j]).sum()
            assert got[i, j] == pytest.approx((a[i] & b[j]).sum() / union if union else 0.0)
    assert iou_matrix(a[:0], b).shape == (0, 5)


def test_iou_threshold_edge():
    # One pixel inside four: IoU exactly 0.25.
    cur = instances([box(0, 1, 0, 1)], ["car"])
    other = instances([box(0, 1, 0, 4)], ["car"], ids=[7])
    idx, iou = best_matches(cur, other, iou_threshold=0.25)
    assert idx.tolist() == [0] and iou.tolist() == [0.25]
    idx, _ = best_matches(cur, other, iou_threshold=0.26)
    assert idx.tolist() == [-1]
    # Disjoint masks never match, even with a threshold of 0.
    idx, _ = best_matches(cur, instances([box(5, 6, 5, 6)], ["car"]), iou_threshold=0.0)
    assert idx.tolist() == [-1]


def test_best_match_per_neighbour():
    cur = instances([box(0, 10, 0, 10)], ["car"])
    other = instances(
        [box(0, 10, 5, 15), box(0, 10, 1, 11), box(0, 10, 0, 10)], ["car", "car", "pedestrian"], ids=[4, 5, 6]
    )
    idx, iou = best_matches(cur, other, iou_threshold=0.25)
    assert idx.tolist() == [1] and iou[0] == pytest.approx(90 / 110)


def test_linked_matches_follow_the_track_until_it_ends():
    # An object drifting 2 columns per frame; in t+3 it is gone, in t+4 back (the track has ended).
    frames = [instances([box(2, 8, 2 + 2 * s, 10 + 2 * s)], ["car"], ids=[10 + s]) for s in range(5)]
    frames[3] = instances([box(14, 18, 0, 4)], ["car"], ids=[99])
    index, iou = linked_matches(frames[0], frames[1:], iou_threshold=0.25)
    assert index[:, 0].tolist() == [0, 0, -1, -1]
    assert iou[0, 0] == pytest.approx(36 / 60) and iou[2, 0] == 0.0
    # A missing frame ends every track there.
    index, _ = linked_matches(frames[0], [frames[1], None, frames[2]], iou_threshold=0.25)
    assert index[:, 0].tolist() == [0, -1, -1]


def test_mutual_matches_only():
    # The match's best instance in t is a (IoU 0.9 against c's 0.46): with mutual, c keeps no match at all.
    a, c = box(0, 10, 0, 10), box(0, 10, 4, 14)
    cur = instances([a, c], ["car", "car"])
    other = instances([box(0, 10, 1, 10)], ["car"], ids=[7])
    idx, _ = best_matches(cur, other, iou_threshold=0.25)
    assert idx.tolist() == [0, 0]
    idx, iou = best_matches(cur, other, iou_threshold=0.25, mutual=True)
    assert idx.tolist() == [0, -1] and iou[1] == 0.0
    index, _ = linked_matches(cur, [other, other], iou_threshold=0.25, mutual=True)
    assert index[:, 1].tolist() == [-1, -1]
