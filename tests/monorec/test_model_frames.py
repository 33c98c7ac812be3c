"""``monorec pointcloud`` (monorec/model_frames.py, the CLI) on synthetic shards.

The model is a full MonoRecModel (depth and mask modules) with seeded random
weights: its depths and masks are meaningless, but the cloud must be exactly
its depths back-projected, and the flags must select the pixels they say.
The training recipe test runs the command on a trained checkpoint.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers.cloud_checks import read_points

from monorec.checkpoints import save_checkpoint
from monorec.cli import main
from monorec.data import ShardDataset
from monorec.evaluation import predict
from monorec.model import MonoRecModel
from monorec.pointcloud import roi_mask

pytestmark = pytest.mark.usefixtures("one_thread")
H, W = 64, 128
ALL_DEPTHS = ["--min-depth", "0", "--max-depth", "1000"]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = MonoRecModel(pretrain_mode=0)
    config = {"arch": {"type": "MonoRecModel", "args": {"pretrain_mode": 0}}}
    return save_checkpoint(tmp_path_factory.mktemp("random_full") / "full.pth", model, config=config)


@pytest.fixture(scope="module")
def predicted(checkpoint, mask_shards):
    """Frame id -> (depth, mask) as ``monorec predict`` computes them."""
    from monorec.model import model_from_checkpoint

    model = model_from_checkpoint(checkpoint).eval()
    dataset = ShardDataset(mask_shards, return_stereo=False, return_mvobj_mask=False, target="gt")
    return {p.frame_id: (p.depth, p.mask) for p in predict(model, dataset)}


def cloud(checkpoint, shards, out, *extra) -> int:
    return main(
        ["pointcloud", "--checkpoint", str(checkpoint), "--shards", str(shards), "--out", str(out), "--device", "cpu"]
        + [str(e) for e in extra]
    )


def test_one_keyframe_is_its_depth_back_projected(checkpoint, mask_shards, predicted, tmp_path, capsys):
    frame = sorted(predicted)[3]
    assert (
        cloud(
            checkpoint,
            mask_shards,
            tmp_path / "k.ply",
            "--frames",
            f"{frame}:{frame}",
            "--keep-moving",
            "--roi",
            0,
            H,
            0,
            W,
            *ALL_DEPTHS,
        )
        == 0
    )
    points, colours = read_points(tmp_path / "k.ply")
    assert len(points) == H * W
    dataset = ShardDataset(mask_shards, return_stereo=False, return_mvobj_mask=False, target="gt")
    index = next(i for i, s in enumerate(dataset.samples) if int(s["frame_id"]) == frame)
    sample, _ = dataset[index]
    pose, k = sample["keyframe_pose"].double().numpy(), sample["keyframe_intrinsics"].double().numpy()
    cam = (points - pose[:3, 3]) @ pose[:3, :3]
    u = k[0, 0] * cam[:, 0] / cam[:, 2] + k[0, 2]
    v = k[1, 1] * cam[:, 1] / cam[:, 2] + k[1, 2]
    ys, xs = np.mgrid[0:H, 0:W]
    np.testing.assert_allclose(u, xs.ravel(), atol=2e-3)
    np.testing.assert_allclose(v, ys.ravel(), atol=2e-3)
    np.testing.assert_allclose(cam[:, 2], predicted[frame][0].ravel(), rtol=1e-5)
    rgb = np.round((sample["keyframe"].numpy() + 0.5) * 255).astype(np.uint8).reshape(3, -1).T
    np.testing.assert_array_equal(colours, rgb)


def test_official_mask_rule_flags(checkpoint, mask_shards, predicted, tmp_path, capsys):
    frames = len(predicted)
    roi = int(roi_mask((H, W), None).sum())  # the official ROI scaled to 64 x 128
    # Nothing moving: every keyframe with a full 5-frame window gives its whole ROI.
    assert cloud(checkpoint, mask_shards, tmp_path / "a.ply", "--mask-threshold", 1.5, *ALL_DEPTHS) == 0
    assert len(read_points(tmp_path / "a.ply")[0]) == (frames - 4) * roi
    assert f"{frames - 4} keyframes" in capsys.readouterr().out
    # Everything moving: nothing is left.
    assert cloud(checkpoint, mask_shards, tmp_path / "b.ply", "--mask-threshold", 0, *ALL_DEPTHS) == 0
    assert len(read_points(tmp_path / "b.ply")[0]) == 0
    # The default rule on this model's masks: the pixels static in all 5 frames after the 33 x 33 box.
    probability = np.stack([predicted[f][1] for f in sorted(predicted)])
    moving = (
        torch.nn.functional.max_pool2d(torch.from_numpy(probability >= 0.1).float()[:, None], 33, stride=1, padding=16)[
            :, 0
        ].numpy()
        > 0
    )
    expected = sum(
        int((~moving[i - 2 : i + 3].any(0) & roi_mask((H, W), None)[0, 0].numpy()).sum()) for i in range(2, frames - 2)
    )
    assert cloud(checkpoint, mask_shards, tmp_path / "c.ply", *ALL_DEPTHS) == 0
    assert len(read_points(tmp_path / "c.ply")[0]) == expected


def test_drop_voxel_every_and_preview(checkpoint, mask_shards, predicted, tmp_path, capsys):
    frame = sorted(predicted)[2]
    one = ["--keep-moving", "--roi", 0, H, 0, W, *ALL_DEPTHS, "--frames", f"{frame}:{frame}"]
    assert (
        cloud(checkpoint, mask_shards, tmp_path / "d.ply", *one, "--drop", 0.75, "--preview", tmp_path / "d.png") == 0
    )
    assert abs(len(read_points(tmp_path / "d.ply")[0]) / (H * W) - 0.25) < 0.03 and (tmp_path / "d.png").is_file()
    assert cloud(checkpoint, mask_shards, tmp_path / "v.ply", *one, "--voxel", 20.0) == 0
    points = read_points(tmp_path / "v.ply")[0]
    assert 0 < len(points) < H * W and len(np.unique(np.floor(points / 20.0), axis=0)) == len(points)
    assert cloud(checkpoint, mask_shards, tmp_path / "e.ply", "--keep-moving", *ALL_DEPTHS, "--every", 2) == 0
    roi = int(roi_mask((H, W), None).sum())
    assert len(read_points(tmp_path / "e.ply")[0]) == roi * ((len(predicted) + 1) // 2)


@pytest.mark.parametrize(
    "extra", [["--mask-box", "32"], ["--mask-window", "4"], ["--min-depth", "30"], ["--sequence", "99"]]
)
def test_bad_options_exit_2(checkpoint, mask_shards, tmp_path, capsys, extra):
    assert cloud(checkpoint, mask_shards, tmp_path / "x.ply", *extra) == 2
    assert "error:" in capsys.readouterr().err and not (tmp_path / "x.ply").exists()
