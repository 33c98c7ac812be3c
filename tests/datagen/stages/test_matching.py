"""Temporal matching: IoU, class, the mean over matches, undecided, sequence ends."""

import numpy as np
import pytest
from helpers.instance_masks import H, W, box, instances

from datagen.stages.instance_links import iou_matrix
from datagen.stages.matching import (
    ScoredInstances,
    match_frame,
    match_instances,
    score_instances,
    undecided_pixels,
)

THRESHOLDS = dict(iou_threshold=0.25, moving_ratio_threshold=0.4)


def moving_with_ratio(mask, ratio):
    """A moving map covering ``ratio`` of ``mask``'s pixels (row-major order)."""
    moving = np.zeros((H, W), bool)
    idx = np.flatnonzero(mask)
    moving.flat[idx[: int(round(ratio * len(idx)))]] = True
    return moving


def scored(masks, classes, ratios, ids=None, evidence=None, min_evidence=20):
    inst = instances(masks, classes, ids)
    moving = np.zeros((H, W), bool)
    for m, r in zip(masks, ratios):
        moving |= moving_with_ratio(m, r)
    ev = np.ones((H, W), bool) if evidence is None else evidence
    return score_instances(inst, moving, ev, min_evidence_pixels=min_evidence)


def test_class_mismatch_is_not_matched():
    cur = scored([box(0, 10, 0, 10)], ["car"], [0.0])
    prev = scored([box(0, 10, 0, 10)], ["pedestrian"], [1.0])
    r = match_frame(cur, prev, None, **THRESHOLDS)
    assert r.records[0].match_prev is None and r.records[0].decision == "static"


def test_mean_includes_neighbours():
    mask = box(2, 12, 2, 12)
    cur = scored([mask], ["car"], [0.3])
    prev = scored([mask], ["car"], [0.6], ids=[11])
    nxt = scored([box(2, 12, 3, 13)], ["car"], [0.6], ids=[12])
    alone = match_frame(cur, None, None, **THRESHOLDS)
    assert alone.records[0].decision == "static" and not alone.has_moving_object
    both = match_frame(cur, prev, nxt, **THRESHOLDS)
    rec = both.records[0]
    assert rec.decision == "moving" and rec.mean_ratio == pytest.approx(0.5)
    assert rec.match_prev == (11, 1.0) and rec.match_next[0] == 12 and rec.match_next[1] == pytest.approx(90 / 110)
    assert rec.match_prev_ratio == pytest.approx(0.6) and rec.moving_ratio == pytest.approx(0.3)
    assert np.array_equal(both.mask, mask)


def test_threshold_is_strict():
    cur = scored([box(0, 10, 0, 10)], ["car"], [0.4])
    assert match_frame(cur, None, None, **THRESHOLDS).records[0].decision == "static"


def test_undecided_without_evidence():
    mask = box(0, 10, 0, 10)
    no_evidence = np.zeros((H, W), bool)
    no_evidence[0, :5] = True  # 5 evidence pixels < 20
    cur = scored([mask], ["car"], [1.0], evidence=no_evidence)
    prev = scored([mask], ["car"], [1.0], evidence=no_evidence)
    r = match_frame(cur, prev, None, **THRESHOLDS)
    rec = r.records[0]
    assert rec.decision == "undecided" and rec.moving_ratio is None and rec.mean_ratio is None
    assert rec.evidence_pixels == 5 and rec.match_prev is not None
    assert not r.mask.any()


def test_left_to_matches_when_own_evidence_is_short():
    mask = box(0, 10, 0, 10)
    little = np.zeros((H, W), bool)
    little[0, :5] = True
    cur = scored([mask], ["car"], [0.0], evidence=little)
    nxt = scored([mask], ["car"], [0.9])
    rec = match_frame(cur, None, nxt, **THRESHOLDS).records[0]
    assert rec.moving_ratio is None and rec.mean_ratio == pytest.approx(0.9) and rec.decision == "moving"


def test_sequence_ends_use_the_existing_neighbour():
    mask = box(0, 10, 0, 10)
    cur = scored([mask], ["car"], [0.2])
    nxt = scored([mask], ["car"], [1.0])
    start = match_frame(cur, None, nxt, **THRESHOLDS).records[0]
    assert start.match_prev is None and start.mean_ratio == pytest.approx(0.6) and start.decision == "moving"
    end = match_frame(cur, nxt, None, **THRESHOLDS).records[0]
    assert end.match_next is None and end.mean_ratio == pytest.approx(0.6)


def test_moving_pixels_without_evidence_do_not_count():
    mask = box(0, 10, 0, 10)
    inst = instances([mask], ["car"])
    moving = mask.copy()
    evidence = np.zeros((H, W), bool)
    evidence[0:10, 0:5] = True
    moving[0:10, 0:5] = False  # moving only where there is no evidence
    s = score_instances(inst, moving, evidence, min_evidence_pixels=20)
    assert s.evidence_pixels.tolist() == [50] and s.moving_pixels.tolist() == [0] and s.ratios.tolist() == [0.0]


def test_match_instances_from_maps_and_union():
    a, b, c = box(0, 5, 0, 5), box(10, 15, 10, 15), box(0, 5, 20, 30)
    inst = instances([a, b, c], ["car", "car", "pedestrian"], ids=[1001, 1002, 2001])
    moving = a | c
    evidence = np.ones((H, W), bool)
    r = match_instances(inst, moving, evidence, None, (inst, moving, evidence), min_evidence_pixels=20, **THRESHOLDS)
    assert [x.decision for x in r.records] == ["moving", "static", "moving"]
    assert [x.id for x in r.records] == [1001, 1002, 2001]
    assert np.array_equal(r.mask, a | c) and r.mask.dtype == bool
    assert r.records[0].pixels == 25 and r.records[0].cls == "car" and r.records[0].score == pytest.approx(0.9)


def test_empty_frames():
    empty = score_instances(instances([], []), np.zeros((H, W), bool), np.ones((H, W), bool), min_evidence_pixels=1)
    r = match_frame(empty, empty, empty, **THRESHOLDS)
    assert r.records == () and r.mask.shape == (H, W) and not r.mask.any()
    cur = scored([box(0, 10, 0, 10)], ["car"], [1.0])
    assert match_frame(cur, empty, None, **THRESHOLDS).records[0].match_prev is None


def test_bad_maps():
    inst = instances([box(0, 2, 0, 2)], ["car"])
    with pytest.raises(ValueError, match="moving must be"):
        score_instances(inst, np.zeros((H, W), np.uint8), np.ones((H, W), bool), min_evidence_pixels=1)
    with pytest.raises(ValueError, match="different sizes"):
        iou_matrix(inst.masks, np.zeros((1, 3, 3), bool))


def test_ratio_over_mask_counts_every_instance_pixel():
    mask = box(0, 10, 0, 10)  # 100 pixels
    inst = instances([mask], ["car"])
    evidence = np.zeros((H, W), bool)
    evidence[0:5, 0:10] = True  # 50 evidence pixels
    moving = evidence.copy()
    moving[0:2, 0:10] = False  # 30 moving pixels with evidence
    over_evidence = score_instances(inst, moving, evidence, min_evidence_pixels=20)
    over_mask = score_instances(inst, moving, evidence, min_evidence_pixels=20, ratio_over="mask")
    assert over_evidence.ratios.tolist() == [0.6] and over_mask.ratios.tolist() == [0.3]
    # The evidence minimum still applies; 0 means none (then any instance has a ratio over its mask).
    assert np.isnan(score_instances(inst, moving, evidence, min_evidence_pixels=51, ratio_over="mask").ratios[0])
    blind = score_instances(inst, moving, np.zeros((H, W), bool), min_evidence_pixels=0, ratio_over="mask")
    assert blind.ratios.tolist() == [0.0]
    assert np.isnan(score_instances(inst, moving, np.zeros((H, W), bool), min_evidence_pixels=0).ratios[0])
    with pytest.raises(ValueError, match="ratio_over"):
        score_instances(inst, moving, evidence, min_evidence_pixels=0, ratio_over="pixels")


def test_track_pooling_averages_over_linked_matches():
    mask = box(2, 12, 2, 12)

    def frame(ratio, f, evidence=None):
        s = scored([mask], ["car"], [ratio], ids=[100 + f], evidence=evidence)
        return ScoredInstances(s.instances, s.evidence_pixels, s.moving_pixels, s.ratios, f)

    little = np.zeros((H, W), bool)
    little[2, 2:7] = True  # 5 evidence pixels: no ratio of its own
    cur, prev, nxt = frame(0.0, 10, little), frame(0.0, 9, little), frame(1.0, 11)
    far = [frame(1.0, 8), frame(1.0, 7)]
    later = [frame(0.0, 12, little), None]
    near_only = match_frame(cur, prev, nxt, **THRESHOLDS).records[0]
    assert near_only.mean_ratio == pytest.approx(1.0) and near_only.track is None
    pooled = match_frame(cur, prev, nxt, earlier=far, later=later, **THRESHOLDS).records[0]
    assert pooled.mean_ratio == pytest.approx(1.0) and pooled.decision == "moving"
    assert [(m.frame, m.id, m.moving_ratio) for m in pooled.track] == [(8, 108, 1.0), (7, 107, 1.0), (12, 112, None)]
    # A majority over the track outvotes one frame.
    static_track = [frame(0.0, 8), frame(0.0, 7)]
    rec = match_frame(cur, prev, nxt, earlier=static_track, later=[frame(0.0, 12)], **THRESHOLDS).records[0]
    assert rec.mean_ratio == pytest.approx(0.25) and rec.decision == "static"
    # Tracking with no frame beyond t+-1 gives today's mean and an empty track.
    same = match_frame(cur, prev, nxt, earlier=[], later=[], **THRESHOLDS).records[0]
    assert same.mean_ratio == near_only.mean_ratio and same.track == ()


def test_undecided_pixels_leave_out_the_mask():
    a, b, c = box(0, 5, 0, 5), box(3, 8, 3, 8), box(10, 15, 10, 15)
    inst = instances([a, b, c], ["car", "car", "car"])
    evidence = np.zeros((H, W), bool)
    evidence[a] = True
    evidence[c] = True
    r = match_instances(inst, a.copy(), evidence, min_evidence_pixels=5, **THRESHOLDS)
    assert [x.decision for x in r.records] == ["moving", "undecided", "static"]
    ignore = undecided_pixels(r, inst)
    assert np.array_equal(ignore, b & ~a) and not (ignore & r.mask).any()
    with pytest.raises(ValueError, match="records"):
        undecided_pixels(r, instances([a], ["car"]))


def test_track_weighting_and_min_ratios():
    """match.weighting: iou weighs each match by the link IoUs from t; match.min_ratios: too few ratios, undecided."""
    mask = box(2, 12, 2, 12)  # 100 pixels
    cur = scored([mask], ["car"], [0.0])
    prev = scored([box(2, 12, 7, 17)], ["car"], [1.0], ids=[11])  # IoU 50 / 150 = 1/3
    plain = match_frame(cur, prev, None, **THRESHOLDS).records[0]
    assert plain.mean_ratio == pytest.approx(0.5) and plain.decision == "moving"
    weighted = match_frame(cur, prev, None, weighting="iou", **THRESHOLDS).records[0]
    assert weighted.mean_ratio == pytest.approx((1 / 3) / (1 + 1 / 3)) and weighted.decision == "static"
    with pytest.raises(ValueError, match="weighting"):
        match_frame(cur, prev, None, weighting="area", **THRESHOLDS)
    # Two ratios (its own and t-1's): enough for min_ratios 2, not for 3.
    assert match_frame(cur, prev, None, min_ratios=2, **THRESHOLDS).records[0].decision == "moving"
    few = match_frame(cur, prev, None, min_ratios=3, **THRESHOLDS).records[0]
    assert few.decision == "undecided" and few.mean_ratio is None and few.moving_ratio == 0.0
