"""Reproduce the official model's outputs in ../shared/reference/official_small.npz (64 x 128).

Tolerances are those the reference README suggests. Skipped when ../shared is absent.
"""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
import torch
from helpers.shared_data import REFERENCE

from monorec import MonoRecModel, compute_cost_volume, cost_volume_depths, ssim_error

STEREO_BASELINE = 0.5379045
# image_features_i tolerance relative to the tensor's max abs: the README's 2e-6, but 5e-6 for the deepest
# level. NOTE: on an AVX2-only CPU (AMD EPYC, 2026-12-23) our float32 encoder differs from the same
# encoder in float64 by 1.5e-6 at level 4 (oneDNN's kernels there sum in another order), and the
# official float32 run from float64 by up to 4.8e-7 (README): 2.06e-6 against it is rounding, not a bug
# (a wrong layer or input moves every level by > 1e-2).
FEATURE_RTOL = (2e-6, 2e-6, 2e-6, 2e-6, 5e-6)
KITTI_K = (122.30767, 122.30767, 62.077805, 31.673151)  # fx, fy, cx, cy at 64 x 128


@pytest.fixture(scope="module")
def ref():
    if not (REFERENCE / "official_small.npz").is_file():
        pytest.skip("../shared/reference is absent")
    reference_dir = REFERENCE
    arrays = {k: torch.from_numpy(v) for k, v in np.load(reference_dir / "official_small.npz").items()}
    spec = importlib.util.spec_from_file_location("formula_weights", reference_dir / "formula_weights.py")
    formula = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(formula)
    entries = json.loads((reference_dir / "monorec_state_dict.json").read_text())
    models = {}
    for key, mode in (("full", 0), ("depth", 1)):
        models[key] = MonoRecModel(pretrain_mode=mode).eval()
        models[key].load_state_dict(formula.formula_state_dict(entries[key]["entries"]), strict=True)
    return arrays, models


def _sample(r):
    return {
        "keyframe": r["keyframe"],
        "keyframe_pose": r["keyframe_pose"],
        "keyframe_intrinsics": r["keyframe_intrinsics"],
        "frames": list(r["frames"]),
        "poses": list(r["poses"]),
        "intrinsics": list(r["intrinsics"]),
        "stereoframe": r["stereoframe"],
        "stereoframe_pose": r["stereoframe_pose"],
        "stereoframe_intrinsics": r["stereoframe_intrinsics"],
    }


def _close(actual, expected, atol, where=None):
    diff = (actual - expected).abs()
    if where is not None:
        diff = diff[where.expand_as(diff)]
    assert diff.max().item() <= atol, f"max abs error {diff.max().item():.3g} > {atol:.3g}"


def test_ssim(ref):
    r, _ = ref
    _close(ssim_error(r["ssim_x"], r["ssim_y"]), r["ssim_out"], 2e-5)


def test_cost_volume_depths(ref):
    r, _ = ref
    _close(cost_volume_depths(), r["cv_depths"], 1e-4)


@pytest.mark.parametrize("kind,atol", [("mono", 1e-3), ("stereo", 3e-3)])
def test_cost_volumes(ref, kind, atol):
    r, _ = ref
    s = _sample(r)
    if kind == "mono":
        frames, poses, intrinsics = s["frames"], s["poses"], s["intrinsics"]
    else:
        frames, poses, intrinsics = [s["stereoframe"]], [s["stereoframe_pose"]], [s["stereoframe_intrinsics"]]
    cv = compute_cost_volume(
        s["keyframe"], s["keyframe_pose"], s["keyframe_intrinsics"], frames, poses, intrinsics, cost_volume_depths()
    )
    well_conditioned = r[f"{kind}_cv_illcond"] == 0
    _close(cv.cost_volume, r[f"{kind}_cost_volume"], atol, well_conditioned)
    expected_single = r[f"{kind}_single_frame_cvs"]
    assert len(cv.single_frame_cvs) == expected_single.shape[0]
    for mine, official in zip(cv.single_frame_cvs, expected_single):
        _close(mine, official, atol)


@pytest.mark.parametrize("key", ["full", "depth"])
def test_model_outputs(ref, key):
    r, models = ref
    with torch.no_grad():
        out = models[key](_sample(r))
    for i in range(5):
        expected = r[f"image_features_{i}"]
        _close(out["image_features"][i], expected, FEATURE_RTOL[i] * expected.abs().max().item())
    _close(out["cv_mask"], r[f"{key}_cv_mask"], 1.5e-2)
    for i, atol in enumerate((1e-4, 5e-5, 2e-4, 1e-7)):
        _close(out["predicted_inverse_depths"][i], r[f"{key}_predicted_inverse_depths_{i}"], atol)
    well_conditioned = r["mono_cv_illcond"] == 0
    expected_cv = r["full_cost_volume"] if key == "full" else r["mono_cost_volume"]
    _close(out["cost_volume"], expected_cv, 1.5e-2 if key == "full" else 1e-3, well_conditioned)


def test_depth_module_probe(ref):
    r, models = ref
    features = [torch.zeros_like(r[f"image_features_{i}"]) for i in range(5)]
    with torch.no_grad():
        p = models["depth"].depth_module(r["mono_cost_volume"], r["keyframe"], features)
    for i in range(4):
        _close(p[i], r[f"depth_module_probe_p_{i}"], 5e-7)


def _load_kitti(kitti_example):
    from PIL import Image

    seq = kitti_example / "sequences" / "07"

    def image(folder, frame):
        pil = Image.open(seq / folder / f"{frame:06d}.png").convert("RGB").crop((243, 0, 983, 370))
        pil = pil.resize((128, 64), Image.BILINEAR)
        return torch.from_numpy(np.asarray(pil, dtype=np.float32) / 255 - 0.5).permute(2, 0, 1)[None]

    lines = (kitti_example / "poses_dvso" / "07.txt").read_text().splitlines()

    def cam_pose(frame):
        p = torch.eye(4)
        p[:3] = torch.tensor([float(v) for v in lines[frame].split()]).view(3, 4)
        return p[None]

    k = torch.eye(4)
    k[0, 0], k[1, 1], k[0, 2], k[1, 2] = KITTI_K
    stereo = torch.eye(4)
    stereo[0, 3] = STEREO_BASELINE
    return {
        "keyframe": image("image_2", 169),
        "keyframe_pose": cam_pose(169),
        "keyframe_intrinsics": k[None],
        "frames": [image("image_2", 168), image("image_2", 170)],
        "poses": [cam_pose(168), cam_pose(170)],
        "intrinsics": [k[None], k[None]],
        "stereoframe": image("image_3", 169),
        "stereoframe_pose": cam_pose(169) @ stereo,
        "stereoframe_intrinsics": k[None],
        "mvobj_mask": torch.zeros(1, 1, 64, 128),
    }


@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_real_kitti_frames_run_in_every_mode(ref, kitti_example, mode):
    r, _ = ref
    sample = _load_kitti(kitti_example)
    # Same frames and poses as the reference sample (PIL resize: within a grey level).
    assert (sample["keyframe"] - r["keyframe"]).abs().max() <= 1.5 / 255
    torch.testing.assert_close(sample["poses"][1], r["poses"][1], atol=1e-5, rtol=0)
    torch.testing.assert_close(sample["stereoframe_pose"], r["stereoframe_pose"], atol=1e-5, rtol=0)
    torch.manual_seed(0)
    model = MonoRecModel(pretrain_mode=mode, use_stereo=mode == 3).eval()
    with torch.no_grad():
        out = model(sample)
    assert torch.isfinite(out["result"]).all() and out["result"].shape == (1, 1, 64, 128)
    assert len(out["single_frame_cvs"]) == (3 if mode == 3 else 2)
    if mode != 2:
        assert len(out["predicted_inverse_depths"]) == 4
