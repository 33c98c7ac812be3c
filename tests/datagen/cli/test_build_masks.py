"""`datagen build-masks`: official layout, determinism, failure reporting, bad input (exit 2, nothing written)."""

import json
import shutil

import numpy as np
import pytest
from helpers.mask_cli import CONFIG, FRAMES, SIZE, SMALL, build

from datagen.cli import main
from workflows.cache import read_manifest


def test_official_layout(small_masks):
    run = small_masks
    seq = run / "sequences" / "00"
    files = sorted((seq / "mvobj_mask").glob("*.npy"))
    assert [f.name for f in files] == [f"{i:06d}.npy" for i in range(FRAMES)]
    for f in files:
        mask = np.load(f)
        assert mask.shape == SIZE and mask.dtype == bool
    index = json.loads((seq / "index_mask.json").read_text())
    assert list(index) == [str(i) for i in range(FRAMES)]  # str(int(frame_id)), one per frame
    assert all(index[str(i)] == bool(np.load(seq / "mvobj_mask" / f"{i:06d}.npy").any()) for i in range(FRAMES))
    aux = json.loads((seq / "aux" / "000002.json").read_text())
    assert aux["neighbours"] == {"prev": 1, "next": 3}
    assert aux["backends"] == {"instances": "files", "depth": "classical", "perceptual": "ssim"}
    for r in aux["instances"]:
        assert {
            "class",
            "score",
            "pixels",
            "moving_ratio",
            "match_prev",
            "match_next",
            "mean_ratio",
            "decision",
        } <= set(r)
    assert (seq / "aux" / "000002.png").is_file()
    summary = json.loads((run / "summary.json").read_text())
    assert (
        summary["frames"] == FRAMES
        and summary["instances"] == summary["accepted"] + summary["static"] + summary["undecided"]
    )
    assert set(summary["stage_seconds_per_frame"]) == {
        "instances",
        "depth",
        "moving",
        "links",
        "tracks",
        "match",
        "export",
        "index",
    }
    assert summary["failures"] == [] and summary["info"]["status"] == "ok"


def test_two_runs_give_identical_masks(small_synth, small_masks, tmp_path):
    dataset, run = small_synth, small_masks
    out = tmp_path / "again"
    assert build(dataset, out) == 0
    for f in sorted((run / "sequences/00/mvobj_mask").glob("*.npy")):
        assert f.read_bytes() == (out / "sequences/00/mvobj_mask" / f.name).read_bytes()
    assert (run / "sequences/00/index_mask.json").read_bytes() == (out / "sequences/00/index_mask.json").read_bytes()


def test_frames_range_and_rerun_from_cache(small_synth, tmp_path, capsys):
    dataset = small_synth
    out = tmp_path / "part"
    assert build(dataset, out, "--frames", "1:2") == 0
    index = json.loads((out / "sequences/00/index_mask.json").read_text())
    assert list(index) == ["1", "2"]
    capsys.readouterr()
    assert build(dataset, out, "--frames", "1:2") == 0
    assert "0 to compute" in capsys.readouterr().err


NEAR_ONLY = ["--set", "moving.far_frames=0", "--set", "match.track_frames=1"]


def test_a_corrupt_image_fails_its_frames_and_the_rest_complete(small_synth, tmp_path, capsys):
    # The neighbourhood of t-1, t+1 only: far evidence (moving.far_frames) reads frames to t-4, t+4.
    dataset = small_synth
    broken = tmp_path / "broken"
    shutil.copytree(dataset, broken)
    image = broken / "sequences/00/image_2/000000.png"
    image.write_bytes(image.read_bytes()[:200])  # the header survives validation, decoding fails
    out = tmp_path / "out"
    assert build(broken, out, *NEAR_ONLY) == 1
    captured = capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    failed = {(p["frame_id"], p["stage"]) for p in summary["failures"]}
    assert (0, "depth") in failed and (1, "depth") in failed  # frame 1 reads frame 0 as its neighbour
    assert all("000000.png" in p["error"] for p in summary["failures"])
    assert "FAILED" in captured.out and "000000.png" in captured.out
    written = sorted(int(p.stem) for p in (out / "sequences/00/mvobj_mask").glob("*.npy"))
    assert written and 0 not in written and summary["frames"] == len(written)
    assert list(json.loads((out / "sequences/00/index_mask.json").read_text())) == [str(i) for i in written]
    # Frame 2 needs frame 1 only as an optional neighbour (matching, occlusion): it
    # is made without it, as at a sequence end, and that partial result is not cached.
    report = json.loads((out / "run-report.json").read_text())
    partial = {(t["stage"], t["frame"]) for t in report["partial"]}
    assert {("match", 2), ("export", 2), ("index", None)} <= partial and 2 in written
    assert json.loads((out / "sequences/00/aux/000002.json").read_text())["neighbours"]["prev"] is None
    assert "ran without a failed input" in captured.err
    # After the fix, the same command recomputes the failed and the partial
    # results, reuses the rest, and gives the masks of a clean run.
    shutil.copy2(dataset / "sequences/00/image_2/000000.png", image)
    assert build(broken, out, *NEAR_ONLY) == 0
    status = {(t["stage"], t["frame"]): t["status"] for t in read_manifest(out / ".work")["tasks"]}
    assert all(status[("match", f)] == "computed" for f in (0, 1, 2)) and status[("export", 4)] == "cached"
    assert ("match", 4) not in status  # frame 4's export is cached and OUT holds it: nothing upstream is read
    assert status[("depth", 3)] == "cached"  # frame 3 never read frame 0
    clean = tmp_path / "clean"
    assert build(dataset, clean, *NEAR_ONLY) == 0
    for name in ("mvobj_mask", "aux"):
        for f in sorted((clean / "sequences/00" / name).iterdir()):
            assert f.read_bytes() == (out / "sequences/00" / name / f.name).read_bytes(), f.name
    assert (clean / "sequences/00/index_mask.json").read_bytes() == (out / "sequences/00/index_mask.json").read_bytes()


def _break_poses(root):
    poses = root / "poses" / "00.txt"
    poses.write_text("\n".join(poses.read_text().splitlines()[:2]) + "\n")


def _drop_instance_png(root):
    (root / "sequences/00/instances/000003.png").unlink()


def _monocular(root):
    shutil.rmtree(root / "sequences/00/image_3")


@pytest.mark.parametrize(
    "breakage, extra, message",
    [
        (_break_poses, [], "poses"),
        (_drop_instance_png, [], "instance PNG missing"),
        (_monocular, [], "masks need a stereo"),
        (None, ["--frames", "100:200"], "no frame to process"),
        (None, ["--set", "moving.min_votess=2"], "unknown key 'moving.min_votess'"),
        (None, ["--set", "depth.backend=monorec"], "depth.monorec.checkpoint is not set"),
        (
            None,
            ["--set", "depth.backend=monorec", "--set", "depth.monorec.checkpoint=/nonexistent.pth"],
            "checkpoint not found",
        ),
        (None, ["--set", "instances.backend=maskrcnn"], "Mask R-CNN"),
        (None, ["--set", "perceptual.backend=vgg16"], "VGG-16"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(small_synth, tmp_path, capsys, monkeypatch, breakage, extra, message):
    dataset = small_synth
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty_torch_home"))  # no cached weights
    root = dataset
    if breakage is not None:
        root = tmp_path / "ds"
        shutil.copytree(dataset, root)
        breakage(root)
    out = tmp_path / "out"
    assert build(root, out, *extra) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_random_weights_are_loud(small_synth, tmp_path, capsys):
    dataset = small_synth
    out = tmp_path / "rnd"
    code = build(
        dataset,
        out,
        "--frames",
        "1:1",
        "--set",
        "instances.backend=maskrcnn",
        "--set",
        "instances.maskrcnn.random_weights=true",
        "--set",
        "instances.maskrcnn.min_size=64",
        "--set",
        "instances.maskrcnn.max_size=128",
    )
    assert code == 0
    assert "RANDOMLY INITIALISED WEIGHTS" in capsys.readouterr().err
    assert (out / "sequences/00/mvobj_mask/000001.npy").is_file()


def test_models_are_built_once_per_process(small_synth, tmp_path):
    from workflows import worker_state

    worker_state.clear()
    code = build(
        small_synth,
        tmp_path / "vgg",
        "--set",
        "perceptual.backend=vgg16",
        "--set",
        "perceptual.vgg16.random_weights=true",
    )
    assert code == 0
    counts = worker_state.build_counts()
    perceptual = [n for key, n in counts.items() if key[0] == "model" and key[1] == "perceptual"]
    assert perceptual == [1]  # five frames' moving stage, one VGG-16


def test_dask_workers_give_the_same_masks(small_synth, small_masks, tmp_path):
    out = tmp_path / "dask"
    code = main(
        [
            "build-masks",
            "--config",
            CONFIG,
            "--dataset",
            str(small_synth),
            "--sequences",
            "00",
            "--out",
            str(out),
            "--workers",
            "2",
            "--device",
            "cpu",
            *SMALL,
        ]
    )
    assert code == 0
    for f in sorted((small_masks / "sequences/00/mvobj_mask").glob("*.npy")):
        assert f.read_bytes() == (out / "sequences/00/mvobj_mask" / f.name).read_bytes()


def test_the_command_and_its_workers_start_without_torch():
    """The client never runs a stage, so it need not import torch (seconds of setup); workers import it on first use."""
    import subprocess
    import sys

    code = (
        "import sys; from datagen.cli import build_parser; "
        "from datagen.cli.build_masks import resolve_device; build_parser('build-masks'); "
        "import datagen.masks.pipeline, datagen.masks.output_book, workflows.engine; "
        "resolve_device('cpu'); print(sorted(m for m in ('torch', 'torchvision') if m in sys.modules))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
