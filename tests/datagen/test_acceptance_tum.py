"""TUM RGB-D and TUM-Mono sequences through the commands: check, build-shards, build-masks, and monorec's
evaluate, predict and pointcloud (issue 29's acceptance).

Fixtures written here (tests/helpers/tum_fakes.py): 8 or 10 textured frames
of 128 x 96 pixels; shards at 64 x 96. The model is a full MonoRecModel
with seeded random weights written by the project's checkpoint writer: its
depths are meaningless, the commands' plumbing is what is checked.
"""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
import torch
from helpers.cloud_checks import read_points
from helpers.tum_fakes import tum_mono_scene, tum_rgbd_scene

from datagen.cli import main as datagen
from monorec import shard_format
from monorec.checkpoints import save_checkpoint
from monorec.cli import main as monorec
from monorec.data import ShardDataset, ShardError
from monorec.metrics import DEPTH_METRICS
from monorec.model import MonoRecModel

RGBD, MONO = "rgbd_dataset_freiburg3_fake", "sequence_01"
# 640 x 480 fr3 values / 5 for the 128 x 96 fixture.
RGBD_SETS = ["data.layout=tum-rgbd", "data.target_size=[64,96]", "data.tum_rgbd.intrinsics=[107.08,107.84,64.02,49.52]"]
MONO_SETS = ["data.layout=tum-mono", "data.target_size=[64,96]"]
STEREO_MESSAGE = (
    "no right images): auxiliary masks need a stereo frame: the static depth D_t^S is computed from the stereo pair"
)
ALL_DEPTHS = ["--min-depth", "0", "--max-depth", "1000"]


def sets(items) -> list[str]:
    return [x for item in items for x in ("--set", item)]


def quiet(main, argv) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main([str(a) for a in argv])


@pytest.fixture(scope="module")
def threads():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def rgbd(tmp_path_factory):
    root = tmp_path_factory.mktemp("tum_rgbd")
    tum_rgbd_scene(root / RGBD, frames=8)
    return root


@pytest.fixture(scope="module")
def mono(tmp_path_factory):
    root = tmp_path_factory.mktemp("tum_mono")
    tum_mono_scene(root / MONO, frames=10)
    return root


def build_shards(root, name, config_sets, out):
    argv = ["build-shards", "--dataset", root, "--sequences", name, "--out", out, "--no-masks", "--workers", "0"]
    assert quiet(datagen, argv + sets(config_sets)) == 0
    return out


@pytest.fixture(scope="module")
def rgbd_shards(rgbd, tmp_path_factory):
    return build_shards(rgbd, RGBD, RGBD_SETS, tmp_path_factory.mktemp("rgbd_shards") / "shards")


@pytest.fixture(scope="module")
def mono_shards(mono, tmp_path_factory):
    return build_shards(mono, MONO, MONO_SETS, tmp_path_factory.mktemp("mono_shards") / "shards")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    config = {"arch": {"type": "MonoRecModel", "args": {"pretrain_mode": 0}}}
    return save_checkpoint(
        tmp_path_factory.mktemp("tum_model") / "full.pth", MonoRecModel(pretrain_mode=0), config=config
    )


def model_args(command, checkpoint, shards, *extra):
    argv = [command, "--checkpoint", checkpoint, "--shards", shards, "--device", "cpu", "--workers", "0", *extra]
    return [str(a) for a in argv]


# ------------------------------------------------------------------ TUM RGB-D


def test_rgbd_check_summary(rgbd, capsys):
    assert datagen(["check", "--dataset", str(rgbd), "--sequences", RGBD, *sets(RGBD_SETS)]) == 0
    out = capsys.readouterr().out
    assert f"sequence {RGBD} (tum-rgbd layout" in out and "no: monocular dataset" in out
    # 96/128 = 0.75 >= 64/96: new_h = 85.33, y0 = 5, box (0, 5, 128, 91), scale 0.75;
    # fx 107.08 * 0.75, fy 107.84 * 0.75, cx 64.02 * 0.75, cy (49.52 - 16/3) * 0.75.
    assert "crop box (0, 5, 128, 91)" in out
    assert "fx 80.3100  fy 80.8800  cx 48.0150  cy 33.1400" in out
    assert "GT depth      8 of 8 frames (depth.txt, metres = value x 1.035 / 5000.0)" in out
    assert "decoded       8 images (RGB), 8 depth PNGs (16-bit)" in out


def test_rgbd_shards_are_monocular_with_gt_depth(rgbd_shards):
    manifest = shard_format.load_manifest(rgbd_shards)
    assert manifest["source"]["layout"] == "tum-rgbd" and manifest["source"]["stereo"] is False
    assert manifest["layout"]["views"] == ["keyframe", "frame-1", "frame+1"]
    assert "gt_depth" in manifest["layout"]["datasets"] and "sparse_depth" not in manifest["layout"]["datasets"]
    assert manifest["targets"]["gt_depth_samples"] == manifest["targets"]["samples"] == 6
    with pytest.raises(ShardError, match="no stereo frames"):
        ShardDataset(rgbd_shards, return_mvobj_mask=False)
    sample, target = ShardDataset(rgbd_shards, return_stereo=False, return_mvobj_mask=False, target="gt")[0]
    assert "stereoframe" not in sample and target.shape == (1, 64, 96)
    known = target[target > 0]
    # round(2 * 5000 / 1.035) = 9662; 9662 * 1.035 / 5000 = 2.000034 m
    assert known.numel() > 0.8 * 64 * 96 and torch.allclose(known, torch.tensor(1 / 2.000034), rtol=1e-5)


def test_rgbd_evaluate_prints_finite_metrics(checkpoint, rgbd_shards, tmp_path, capsys, threads):
    path = tmp_path / "eval.json"
    assert monorec(model_args("evaluate", checkpoint, rgbd_shards, "--json", path)) == 0
    printed = capsys.readouterr().out
    assert all(name in printed for name in DEPTH_METRICS) and "nan" not in printed and "(6 samples)" in printed
    doc = json.loads(path.read_text())
    assert all(np.isfinite(doc["depth"][k]) for k in DEPTH_METRICS) and doc["mask"] is None


def test_rgbd_pointcloud(checkpoint, rgbd_shards, tmp_path, capsys, threads):
    out = tmp_path / "cloud.ply"
    assert monorec(model_args("pointcloud", checkpoint, rgbd_shards, "--out", out, *ALL_DEPTHS)) == 0
    assert len(read_points(out)) > 0


def test_evaluate_without_a_known_depth_pixel_exits_2(tmp_path, checkpoint, capsys, threads):
    root = tmp_path / "ds"
    tum_rgbd_scene(root / RGBD, frames=4, depth_m=0.0)
    shards = build_shards(root, RGBD, RGBD_SETS, tmp_path / "shards")
    json_path = tmp_path / "eval.json"
    assert monorec(model_args("evaluate", checkpoint, shards, "--json", json_path)) == 2
    err = capsys.readouterr().err
    assert "these shards have no depth targets to measure: none of the 2 samples has a --target gt pixel" in err
    assert not json_path.exists()


# ------------------------------------------------------------------ TUM-Mono


def test_mono_check_summary(mono, capsys):
    assert datagen(["check", "--dataset", str(mono), "--sequences", MONO, *sets(MONO_SETS)]) == 0
    out = capsys.readouterr().out
    assert f"sequence {MONO} (tum-mono layout" in out and "frames        9 (ids 1 .. 9)" in out
    # camera.txt 0.8 1.07 0.5 0.5 on 128 x 96: fx 102.4, fy 102.72, cx 64, cy 48; box (0, 5, 128, 91), scale 0.75
    assert "fx 76.8000  fy 77.0400  cx 48.0000  cy 32.0000" in out
    assert "note          1 of 10 images left out: no pose in result.txt" in out
    assert "decoded       9 images (grey or RGB, grey repeated to 3 channels), 0 depth PNGs" in out


def test_mono_shards_predict_and_pointcloud(checkpoint, mono_shards, tmp_path, capsys, threads):
    manifest = shard_format.load_manifest(mono_shards)
    assert manifest["source"]["layout"] == "tum-mono" and manifest["source"]["stereo"] is False
    assert "stereo" not in manifest["layout"]["views"] and manifest["targets"]["samples"] == 7
    assert not {"gt_depth", "sparse_depth"} & set(manifest["layout"]["datasets"])
    assert monorec(model_args("predict", checkpoint, mono_shards, "--out", tmp_path / "pred")) == 0
    depths = sorted((tmp_path / "pred" / MONO).glob("*_depth.npy"))
    assert [p.name for p in depths] == [f"{f:06d}_depth.npy" for f in range(2, 9)]
    assert np.load(depths[0]).shape == (64, 96)
    out = tmp_path / "cloud.ply"
    assert monorec(model_args("pointcloud", checkpoint, mono_shards, "--out", out, *ALL_DEPTHS)) == 0
    assert len(read_points(out)) > 0


def test_mono_evaluate_exits_2_naming_the_missing_targets(checkpoint, mono_shards, capsys):
    assert monorec(model_args("evaluate", checkpoint, mono_shards)) == 2
    err = capsys.readouterr().err
    assert "these shards have no depth targets to evaluate against: no GT depth (LiDAR / GT)" in err
    assert "dataset 'gt_depth', --target gt; 0 samples with GT depth, 0 with sparse depth of 7" in err


# ------------------------------------------------------------------ build-masks


@pytest.mark.parametrize("layout", ["tum-rgbd", "tum-mono"])
def test_build_masks_refuses_monocular_layouts(rgbd, mono, tmp_path, capsys, layout):
    root, name, config_sets = (rgbd, RGBD, RGBD_SETS) if layout == "tum-rgbd" else (mono, MONO, MONO_SETS)
    out = tmp_path / "masks"
    argv = ["build-masks", "--dataset", str(root), "--sequences", name, "--out", str(out), "--device", "cpu"]
    assert datagen(argv + sets(config_sets)) == 2
    err = capsys.readouterr().err
    assert f"sequence {name} is monocular ({layout} layout, " + STEREO_MESSAGE in err
    assert not out.exists()
