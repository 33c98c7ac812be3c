"""Acceptance of the static point cloud (issue 14) on a fresh synthetic sequence at 256 x 512, configs/classical.yaml.

One build-masks run (module fixture) on 4 frames of a seed never used for
any decision; ``datagen pointcloud`` on it, the PLY read back with plyfile:

* the fused cloud reprojected into a middle frame with its GT pose: of the
  points in front of the GT surface (z <= 1.1 z_gt), the median
  |z / z_gt - 1| <= 0.05 and at most 5% more than 20% in front (floaters);
* one keyframe alone (``--frames k:k``, keyframes with both temporal
  neighbours): at most 1% of its points on GT moving pixels (and, so that
  the check can fail, far more with ``--keep-moving``);
* at least 20k points per 24 frames.

The figures on a 24-frame scene are in docs/pointcloud.md (benchmarks/pointcloud.py).
"""

import pytest
from helpers.cloud_checks import gt_depth_of, gt_moving_of, read_points, reproject
from helpers.mask_cli import build

from datagen.cli import main
from datagen.out.run_config import recorded_config
from datagen.readers import open_sequence
from datagen.synth import synthesize

SEED = 23  # not among the mask rule's tuning (0-7, 10, 13, 14) or test seeds (20-22)
FRAMES = 4
MIDDLE = FRAMES // 2
INTERIOR = tuple(range(1, FRAMES - 1))  # keyframes matched with t-1 and t+1
MAX_MEDIAN_REL, MAX_FLOATERS, MAX_ON_MOVING = 0.05, 0.05, 0.01
POINTS_PER_24_FRAMES = 20_000


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("cloud_accept")
    dataset, out = root / "dataset", root / "masks"
    synthesize(dataset, frames=FRAMES, seed=SEED, size=(256, 512))
    assert build(dataset, out, small=False) == 0
    reader = open_sequence(dataset, "00", recorded_config(out).data)
    return dataset, out, reader


def pointcloud(dataset, out, ply, *extra):
    argv = ["pointcloud", "--dataset", str(dataset), "--sequences", "00", "--masks", str(out), "--out", str(ply)]
    assert main(argv + [str(e) for e in extra]) == 0
    return read_points(ply)[0]


def test_fused_cloud_matches_the_ground_truth_surface(run, tmp_path, capsys):
    dataset, out, reader = run
    points = pointcloud(dataset, out, tmp_path / "cloud.ply", "--preview", tmp_path / "cloud.png")
    r = reproject(points, reader.pose(MIDDLE), reader.intrinsics, gt_depth_of(dataset, "00", MIDDLE, reader))
    print(f"\nfused {FRAMES} frames into frame {MIDDLE}: {r}")
    assert r.points >= POINTS_PER_24_FRAMES * FRAMES / 24
    assert r.in_front > 0.5 * r.points
    assert r.median_rel <= MAX_MEDIAN_REL and r.floaters <= MAX_FLOATERS
    assert (tmp_path / "cloud.png").is_file()
    assert 'alt="point-cloud preview"' in (out / "report.html").read_text()  # the report shows it


@pytest.mark.parametrize("frame", INTERIOR)
def test_one_keyframe_leaves_out_the_moving_objects(run, tmp_path, capsys, frame):
    dataset, out, reader = run
    moving = gt_moving_of(dataset, "00", frame)
    truth = gt_depth_of(dataset, "00", frame, reader)
    masked = reproject(
        pointcloud(dataset, out, tmp_path / "k.ply", "--frames", f"{frame}:{frame}"),
        reader.pose(frame),
        reader.intrinsics,
        truth,
        moving,
    )
    kept = reproject(
        pointcloud(dataset, out, tmp_path / "all.ply", "--frames", f"{frame}:{frame}", "--keep-moving"),
        reader.pose(frame),
        reader.intrinsics,
        truth,
        moving,
    )
    print(f"\nframe {frame}: on moving pixels {masked.on_moving:.4f} (keep-moving {kept.on_moving:.4f})")
    assert masked.visible == masked.points  # a frame's own points all land in it
    assert masked.on_moving <= MAX_ON_MOVING
    assert kept.on_moving > 5 * MAX_ON_MOVING  # the scene has moving objects in range: the check can fail
