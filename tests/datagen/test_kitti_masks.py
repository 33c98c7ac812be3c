"""Real KITTI frames (../shared/data/kitti_example, 07: 000000 and 168-170); skipped when absent.

Files instances are absent there, so build-masks runs with Mask R-CNN on
random weights (plumbing only: the detections are meaningless). The depth
figures are real: abs_rel of D_t and D_t^S (classical backend) against the
annotated LiDAR depth, on the pixels each map flags valid. The MonoRec
backend runs on a checkpoint of the reference "formula weights" (plumbing
only: those weights are not trained, so its depths are meaningless).
"""

import importlib.util
import json

import numpy as np
import pytest
import torch
from helpers.mask_cli import CONFIG
from helpers.shared_data import KITTI_EXAMPLE, REFERENCE

from datagen.cli import main
from datagen.config import load_pipeline_config
from datagen.masks.pipeline import read_views
from datagen.readers import open_sequence
from datagen.stages.depth_classical import classical_depth
from datagen.stages.depth_monorec import load_depth_model, monorec_depth
from monorec.checkpoints import save_checkpoint
from monorec.metrics import depth_metrics
from monorec.model import MonoRecModel

KITTI = ["--set", "data.poses=poses_dvso"]
# abs_rel measured at 256 x 512 (frame 169, both neighbours): D_t 0.058, D_t^S 0.037.
MAX_ABS_REL = {"temporal": 0.1, "static": 0.06}
MIN_COVERAGE = {"temporal": 0.7, "static": 0.8}


def abs_rel(depth, valid, gt):
    target = torch.from_numpy(np.where(valid, gt, 0).astype(np.float32))[None, None]
    return depth_metrics(torch.from_numpy(depth)[None, None], target, inverse=False)["abs_rel"]


@pytest.fixture(scope="module")
def frame_169():
    root = KITTI_EXAMPLE
    if not (root / "sequences" / "07").is_dir():
        pytest.skip("../shared/data/kitti_example is absent")
    cfg = load_pipeline_config(CONFIG, ["data.poses=poses_dvso"])
    reader = open_sequence(root, "07", cfg.data)
    frame = reader.read_frame(169)
    gt = np.where(frame.gt_inv_depth > 0, 1 / np.maximum(frame.gt_inv_depth, 1e-9), 0).astype(np.float32)
    return cfg, read_views(reader, 169, cfg), gt


def test_classical_depth_against_lidar(frame_169):
    cfg, views, gt = frame_169
    maps = classical_depth(views, cfg.cost_volume, cfg.depth.classical)
    lidar = (gt > 0) & (gt <= 80)
    for name, depth, valid in (
        ("temporal", maps.temporal, maps.temporal_valid),
        ("static", maps.static, maps.static_valid),
    ):
        coverage = (valid & lidar).sum() / lidar.sum()
        assert coverage > MIN_COVERAGE[name], (name, coverage)
        assert abs_rel(depth, valid, gt) < MAX_ABS_REL[name], name


def test_monorec_backend_runs_on_formula_weights(frame_169, tmp_path):
    if not (REFERENCE / "formula_weights.py").is_file():
        pytest.skip("../shared/reference is absent")
    spec = importlib.util.spec_from_file_location("formula_weights", REFERENCE / "formula_weights.py")
    formula = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(formula)
    entries = json.loads((REFERENCE / "monorec_state_dict.json").read_text())["depth"]["entries"]
    model = MonoRecModel(pretrain_mode=1)
    model.load_state_dict(formula.formula_state_dict(entries), strict=True)
    path = save_checkpoint(
        tmp_path / "formula.pth", model, config={"arch": {"type": "MonoRecModel", "args": {"pretrain_mode": 1}}}
    )
    cfg, views, gt = frame_169
    loaded = load_depth_model(load_pipeline_config(None, [f"depth.monorec.checkpoint={path}"]).depth.monorec)
    maps = monorec_depth(views, loaded)
    assert maps.temporal.shape == gt.shape and np.isfinite(maps.temporal).all() and np.isfinite(maps.static).all()
    assert maps.temporal_valid.mean() > 0.5 and maps.static_valid.mean() > 0.5


def test_build_masks_with_random_maskrcnn(kitti_example, tmp_path, capsys):
    out = tmp_path / "out"
    code = build_07(kitti_example, out)
    err = capsys.readouterr().err
    assert code == 0
    assert "RANDOMLY INITIALISED WEIGHTS" in err
    assert "frame 0: no temporal frame" in err  # 000000 has no neighbour: skipped, the run goes on
    index = json.loads((out / "sequences/07/index_mask.json").read_text())
    assert list(index) == ["168", "169", "170"]
    for f in (168, 169, 170):
        mask = np.load(out / f"sequences/07/mvobj_mask/{f:06d}.npy")
        assert mask.shape == (256, 512) and mask.dtype == bool
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 3 and [p["frame_id"] for p in summary["skipped"]] == [0]


def build_07(root, out):
    """build-masks on all of 07 (000000 and 168-170) with random-weight Mask R-CNN at a small internal size."""
    return main(
        [
            "build-masks",
            "--config",
            CONFIG,
            "--dataset",
            str(root),
            "--sequences",
            "07",
            "--out",
            str(out),
            "--workers",
            "0",
            "--device",
            "cpu",
            *KITTI,
            "--set",
            "instances.backend=maskrcnn",
            "--set",
            "instances.maskrcnn.random_weights=true",
            "--set",
            "instances.maskrcnn.min_size=64",
            "--set",
            "instances.maskrcnn.max_size=128",
        ]
    )
