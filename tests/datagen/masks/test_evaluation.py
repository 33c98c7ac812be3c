"""MaskEvaluation against ground truth: counts, figures, size limit, GT format checks."""

import json

import numpy as np
import pytest
import torch
from PIL import Image

from datagen.masks.evaluation import Counts, GroundTruthError, evaluate_masks, format_table, frame_counts
from datagen.out import mask_files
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
