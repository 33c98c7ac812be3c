"""MaskEvaluation against ground truth: counts, figures, size limit, GT format checks."""

import json

import numpy as np
import pytest
import torch
from PIL import Image

from datagen.masks.evaluation import Counts, GroundTruthError, evaluate_masks, format_table, frame_counts
from datagen.out import aux_files, mask_files, names
from monorec.metrics import mask_metrics

H, W = 8, 10
MOVING, PARKED = 1001, 1002


def labels():
    lab = np.zeros((H, W), np.int64)
    lab[1:5, 1:5] = MOVING  # 16 pixels
    lab[5:8, 6:10] = PARKED  # 12 pixels
    return lab


STATES = {MOVING: "moving", PARKED: "parked"}


def test_frame_counts_instance_rules():
    lab = labels()
    gt = lab == MOVING
    pred = np.zeros((H, W), bool)
    pred[1:3, 1:5] = True  # 8 of 16 moving pixels: exactly 50% -> found
    pred[5, 6] = True  # 1 of 12 parked pixels: 11/12 >= 90% not covered -> rejected
    c = frame_counts(pred, gt, lab, STATES)
    assert (c.tp, c.fp, c.fn, c.tn) == (8, 1, 8, H * W - 17)
    assert (c.moving, c.moving_found, c.parked, c.parked_rejected) == (1, 1, 1, 1)
    pred[5, 7] = True  # 2 of 12 covered: 10/12 < 90% -> not rejected
    pred[1, 1] = False  # 7 of 16 < 50% -> not found
    c = frame_counts(pred, gt, lab, STATES)
    assert (c.moving_found, c.parked_rejected) == (0, 0)


def test_pixel_figures_match_monorec_mask_metrics():
    rng = np.random.default_rng(0)
    preds, gts = rng.random((3, H, W)) > 0.6, rng.random((3, H, W)) > 0.5
    total = Counts()
    for p, g in zip(preds, gts):
        total.add(frame_counts(p, g, np.zeros((H, W), np.int64), {}))
    ours = total.figures()
    ref = mask_metrics(torch.from_numpy(preds[:, None]).float(), torch.from_numpy(gts[:, None]).float())
    for key in ("precision", "recall", "iou"):
        assert ours[key] == pytest.approx(ref[key])
    empty = Counts(frames=1, tn=5).figures()
    assert empty["iou"] == 1.0 and empty["instance_recall"] is None


def test_min_pixels_leaves_small_instance_frames_out_but_reports_all():
    lab = labels()
    c = frame_counts(np.zeros((H, W), bool), lab == MOVING, lab, STATES, min_pixels=13)
    assert (c.moving, c.moving_all, c.parked, c.parked_all) == (1, 1, 0, 1)


def write_gt(root, frames=(0, 1), fmt="monorec-datagen-gt", version=1, scale=1):
    gt_dir = root / "gt" / "00"
    (gt_dir / "moving").mkdir(parents=True)
    (root / "sequences/00/instances").mkdir(parents=True)
    lab = np.kron(labels(), np.ones((scale, scale), np.int64))
    for f in frames:
        np.save(gt_dir / "moving" / f"{f:06d}.npy", lab == MOVING)
        Image.fromarray(lab.astype(np.uint16)).save(root / "sequences/00/instances" / f"{f:06d}.png")
    doc = {
        "format": fmt,
        "version": version,
        "instances": [{"value": MOVING, "state": "moving"}, {"value": PARKED, "state": "parked"}],
    }
    (gt_dir / "instances.json").write_text(json.dumps(doc))


def test_evaluate_a_prediction_folder(tmp_path):
    write_gt(tmp_path / "gt", frames=(0, 1, 2))
    pred = tmp_path / "pred"
    lab = labels()
    mask_files.write_mask(pred, "00", 0, lab == MOVING)
    mask_files.write_mask(pred, "00", 1, np.zeros((H, W), bool))
    result = evaluate_masks(pred, tmp_path / "gt")
    c = result.sequences["00"]
    assert c.frames == 2 and result.missing["00"] == [2]
    f = c.figures()
    assert f["precision"] == 1.0 and f["recall"] == 0.5 and f["instance_recall"] == 0.5 and f["parked_rejection"] == 1.0
    table = format_table(result)
    assert "overall" in table and "not evaluated" in table
    doc = result.to_json()
    assert doc["sequences"]["00"]["figures"]["iou"] == 0.5 and doc["overall"]["counts"]["frames"] == 2


def test_gt_at_another_resolution_is_resized_like_the_readers(tmp_path):
    write_gt(tmp_path / "gt", scale=2)  # GT at 16 x 20, prediction at 8 x 10
    pred = tmp_path / "pred"
    mask_files.write_mask(pred, "00", 0, labels() == MOVING)
    c = evaluate_masks(pred, tmp_path / "gt").sequences["00"]
    assert c.figures()["iou"] == 1.0 and (c.moving, c.moving_found, c.parked_rejected) == (1, 1, 1)


@pytest.mark.parametrize("fmt, version", [("other", 1), ("monorec-datagen-gt", 99)])
def test_unknown_gt_format_is_refused(tmp_path, fmt, version):
    write_gt(tmp_path / "gt", fmt=fmt, version=version)
    mask_files.write_mask(tmp_path / "pred", "00", 0, np.zeros((H, W), bool))
    with pytest.raises(GroundTruthError, match="expected format"):
        evaluate_masks(tmp_path / "pred", tmp_path / "gt")


def test_missing_prediction_is_an_error(tmp_path):
    write_gt(tmp_path / "gt")
    with pytest.raises(GroundTruthError, match="no predicted masks"):
        evaluate_masks(tmp_path / "nothing", tmp_path / "gt")


def record(value, pixels, decision):
    return {"id": value, "pixels": pixels, "decision": decision}


def test_undecided_instance_frames_are_counted_by_their_ground_truth_state():
    lab = labels()
    decisions = [record(MOVING, 16, "undecided"), record(PARKED, 12, "undecided"), record(7, 30, "undecided")]
    c = frame_counts(np.zeros((H, W), bool), lab == MOVING, lab, STATES, decisions=decisions)
    assert (c.decision_frames, c.instances, c.undecided) == (1, 3, 3)
    assert (c.undecided_moving, c.undecided_parked) == (1, 1)  # id 7 is no GT instance of the frame
    c = frame_counts(np.zeros((H, W), bool), lab == MOVING, lab, STATES, min_pixels=13, decisions=decisions)
    assert (c.instances, c.undecided, c.undecided_moving, c.undecided_parked) == (2, 2, 1, 0)
    assert (c.instances_all, c.undecided_all, c.undecided_moving_all, c.undecided_parked_all) == (3, 3, 1, 1)
    assert c.figures()["undecided_share"] == 1.0


def test_a_record_of_another_instance_source_is_no_gt_instance():
    lab = labels()
    decided = [record(MOVING, 16, "moving"), record(PARKED, 12, "static")]
    c = frame_counts(np.zeros((H, W), bool), lab == MOVING, lab, STATES, decisions=decided)
    assert (c.instances, c.undecided, c.figures()["undecided_share"]) == (2, 0, 0.0)
    other = [record(MOVING, 15, "undecided")]  # the GT instance's value, another mask (pixel counts differ)
    c = frame_counts(np.zeros((H, W), bool), lab == MOVING, lab, STATES, decisions=other)
    assert (c.undecided, c.undecided_moving, c.undecided_parked) == (1, 0, 0)
    none = frame_counts(np.zeros((H, W), bool), lab == MOVING, lab, STATES)
    assert (none.decision_frames, none.instances) == (0, 0) and none.figures()["undecided_share"] is None


def write_aux(pred, frame, records):
    doc = {"schema_version": aux_files.AUX_SCHEMA_VERSION, "frame_id": frame, "instances": records}
    path = names.aux_json_path(pred, "00", frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))


def test_evaluate_counts_the_undecided_of_the_aux_records(tmp_path):
    write_gt(tmp_path / "gt", frames=(0, 1, 2))
    pred = tmp_path / "pred"
    for f in (0, 1, 2):
        mask_files.write_mask(pred, "00", f, np.zeros((H, W), bool))
    write_aux(pred, 0, [record(MOVING, 16, "undecided"), record(PARKED, 12, "static")])
    write_aux(pred, 1, [record(MOVING, 16, "undecided"), record(PARKED, 12, "undecided")])
    result = evaluate_masks(pred, tmp_path / "gt")  # frame 2 has no decisions
    c = result.overall
    assert (c.frames, c.decision_frames, c.instances, c.undecided) == (3, 2, 4, 3)
    assert (c.undecided_moving, c.undecided_parked) == (2, 1)
    doc = result.to_json()
    assert doc["overall"]["counts"]["undecided_moving"] == 2 and doc["overall"]["figures"]["undecided_share"] == 0.75
    table = format_table(result)
    assert "undecided instance-frames: 3 of 4 (75%), GT moving 2, parked 1, no GT instance 0" in table
    assert "(2 of 3 frames have decisions)" in table


def test_unreadable_decisions_are_an_error(tmp_path):
    write_gt(tmp_path / "gt")
    pred = tmp_path / "pred"
    mask_files.write_mask(pred, "00", 0, np.zeros((H, W), bool))
    write_aux(pred, 0, [{"id": MOVING}])
    with pytest.raises(GroundTruthError, match="unreadable decisions"):
        evaluate_masks(pred, tmp_path / "gt")


def test_no_decisions_in_the_prediction_is_said(tmp_path):
    write_gt(tmp_path / "gt")
    mask_files.write_mask(tmp_path / "pred", "00", 0, np.zeros((H, W), bool))
    result = evaluate_masks(tmp_path / "pred", tmp_path / "gt")
    assert "no per-instance decisions" in format_table(result)
