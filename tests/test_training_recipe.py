"""The whole training recipe of docs/training.md on a tiny synthetic sequence, through the real commands.

synth -> shards without masks -> depth bootstrap -> build-masks with the
bootstrapped DepthModule (depth.backend: monorec) -> shards with masks ->
mask bootstrap -> mask refinement -> depth refinement -> predict, evaluate.
One or two optimisation steps per stage at 64 x 128.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest
import torch
from plyfile import PlyData

from datagen.cli import main as datagen
from monorec.cli import main as monorec
from monorec.pointcloud import roi_mask

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SIZE = "64x128"
PIPELINE = ["--config", str(CONFIGS / "demo.yaml"), "--set", "data.target_size=[64,128]"]
# Smoke-run settings: one or two steps per stage, everything in this process.
SMOKE = [
    "trainer.max_steps=2",
    "trainer.steps_per_epoch=1",
    "data.batch_size=2",
    "data.num_workers=0",
    "data.val_batch_size=2",
    "trainer.tensorboard=false",
    "trainer.progress=false",
    "runtime.device=cpu",
]


def run(main, *argv: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()) as err:
        code = main([str(a) for a in argv])
    assert code == 0, f"{' '.join(map(str, argv))} exited {code}:\n{err.getvalue()[-2000:]}"
    return out.getvalue()


def train(stage: str, shards: Path, out: Path, init: Path | None = None) -> Path:
    sets = [x for item in SMOKE for x in ("--set", item)]
    start = ["--init", init] if init is not None else []
    run(
        monorec,
        "train",
        "--config",
        CONFIGS / "train" / f"{stage}.yaml",
        "--shards",
        shards,
        "--val-shards",
        shards,
        "--out",
        out,
        *start,
        *sets,
    )
    assert (out / "model_best.pth").is_file()
    return out / "model_best.pth"


@pytest.mark.slow
def test_training_recipe_end_to_end(tmp_path):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small kernels on a shared 2-core machine: one thread is faster
    try:
        _recipe(tmp_path)
    finally:
        torch.set_num_threads(threads)


def _recipe(tmp: Path) -> None:
    dataset, runs = tmp / "dataset", tmp / "runs"
    run(datagen, "synth", "--out", dataset, "--frames", 8, "--seed", 0, "--size", SIZE)
    run(
        datagen,
        "build-shards",
        *PIPELINE,
        "--dataset",
        dataset,
        "--sequences",
        "00",
        "--out",
        tmp / "shards",
        "--no-masks",
        "--workers",
        0,
    )

    depth = train("depth_bootstrap", tmp / "shards", runs / "depth_bootstrap")

    run(
        datagen,
        "build-masks",
        *PIPELINE,
        "--set",
        "depth.backend=monorec",
        "--set",
        f"depth.monorec.checkpoint={depth}",
        "--dataset",
        dataset,
        "--sequences",
        "00",
        "--out",
        tmp / "masks",
        "--workers",
        0,
    )
    run(
        datagen,
        "build-shards",
        *PIPELINE,
        "--dataset",
        dataset,
        "--sequences",
        "00",
        "--out",
        tmp / "mask_shards",
        "--masks",
        tmp / "masks",
        "--workers",
        0,
    )
    manifest = json.loads((tmp / "mask_shards" / "manifest.json").read_text())
    assert any(s["moving"] for s in manifest["samples"]), "build-masks found no moving object to train on"

    mask = train("mask_bootstrap", tmp / "mask_shards", runs / "mask_bootstrap", init=depth)
    mask_ref = train("mask_refinement", tmp / "mask_shards", runs / "mask_refinement", init=mask)
    final = train("depth_refinement", tmp / "mask_shards", runs / "depth_refinement", init=mask_ref)

    printed = run(
        monorec, "evaluate", "--checkpoint", final, "--shards", tmp / "mask_shards", "--json", tmp / "eval.json"
    )
    assert "abs_rel" in printed and "iou" in printed
    result = json.loads((tmp / "eval.json").read_text())
    assert result["samples"] == len(manifest["samples"]) and result["mask"] is not None
    run(monorec, "predict", "--checkpoint", final, "--shards", tmp / "mask_shards", "--out", tmp / "predictions")
    assert len(list((tmp / "predictions" / "00").glob("*_mask.png"))) == len(manifest["samples"])
    # The static point cloud of the trained model (every depth kept: a 2-step model's depths are far off).
    cloud = tmp / "cloud.ply"
    printed = run(
        monorec,
        "pointcloud",
        "--checkpoint",
        final,
        "--shards",
        tmp / "mask_shards",
        "--out",
        cloud,
        "--keep-moving",
        "--min-depth",
        0,
        "--max-depth",
        1000,
        "--preview",
        tmp / "cloud.png",
    )
    roi = int(roi_mask(tuple(manifest["layout"]["target_size"]), None).sum())
    assert PlyData.read(str(cloud))["vertex"].count == len(manifest["samples"]) * roi
    assert (tmp / "cloud.png").is_file() and "points" in printed
