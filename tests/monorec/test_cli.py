"""The ``monorec`` command: train, predict and evaluate through main(argv), and its exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers.train_fakes import CONFIGS, SMOKE
from PIL import Image

from monorec.cli import main
from monorec.mask_counts import MASK_METRICS
from monorec.metrics import DEPTH_METRICS

pytestmark = pytest.mark.usefixtures("one_thread")
STEP = ("trainer.max_steps=1", "trainer.steps_per_epoch=1", "trainer.monitor=loss")


def train_args(stage: str, shards, out, *extra: str) -> list[str]:
    sets = [x for item in (*SMOKE, *STEP) for x in ("--set", item)]
    return [
        "train",
        "--config",
        str(CONFIGS / "train" / f"{stage}.yaml"),
        "--shards",
        str(shards),
        "--out",
        str(out),
        *sets,
        *extra,
    ]


@pytest.fixture(scope="module")
def full_checkpoint(one_thread, mask_shards, tmp_path_factory):
    """A one-step mask bootstrap: a full model (DepthModule + MaskModule)."""
    out = tmp_path_factory.mktemp("cli_mask_bootstrap")
    assert main(train_args("mask_bootstrap", mask_shards, out, "--set", "init_from=null")) == 0
    return out / "model_best.pth"


def test_train_writes_checkpoints_and_logs(full_checkpoint, capsys):
    out = full_checkpoint.parent
    assert {"checkpoint-epoch1.pth", "model_best.pth", "metrics.csv", "steps.csv", "config.yaml"} <= {
        p.name for p in out.iterdir()
    }


def test_predict_writes_depth_and_mask(full_checkpoint, mask_shards, tmp_path, capsys):
    assert (
        main(["predict", "--checkpoint", str(full_checkpoint), "--shards", str(mask_shards), "--out", str(tmp_path)])
        == 0
    )
    depth = sorted((tmp_path / "00").glob("*_depth.npy"))
    assert len(depth) == 6
    d = np.load(depth[0])
    assert d.shape == (64, 128) and d.dtype == np.float32 and (d > 0).all() and d.max() <= 1 / 0.0025 + 1e-3
    png = np.asarray(Image.open(str(depth[0]).replace(".npy", ".png")))
    assert png.shape == (64, 128, 3) and png.dtype == np.uint8
    mask = np.load(str(depth[0]).replace("_depth.npy", "_mask.npy"))
    assert mask.shape == (64, 128) and 0 <= mask.min() and mask.max() <= 1
    assert "6 samples (depth and mask)" in capsys.readouterr().out


def test_evaluate_prints_the_papers_columns_and_writes_json(full_checkpoint, mask_shards, tmp_path, capsys):
    path = tmp_path / "eval.json"
    assert (
        main(["evaluate", "--checkpoint", str(full_checkpoint), "--shards", str(mask_shards), "--json", str(path)]) == 0
    )
    printed = capsys.readouterr().out
    assert all(name in printed for name in DEPTH_METRICS + ("iou", "precision", "recall"))
    doc = json.loads(path.read_text())
    assert set(doc["depth"]) == set(DEPTH_METRICS) and set(doc["mask"]) == set(MASK_METRICS)
    assert doc["samples"] == 6 and doc["max_depth_m"] == 80.0 and doc["target"] == "gt"
    assert np.isfinite(doc["depth"]["abs_rel"])


def test_bad_inputs_exit_2(plain_shards, mask_shards, tmp_path, capsys):
    assert main(train_args("mask_bootstrap", plain_shards, tmp_path / "a", "--set", "init_from=null")) == 2
    assert "without masks" in capsys.readouterr().err
    assert main(train_args("depth_bootstrap", plain_shards, tmp_path / "b", "--set", "loss.alpha=1")) == 2
    assert "unknown key 'loss.alpha'" in capsys.readouterr().err
    missing = tmp_path / "none.pth"
    assert main(train_args("mask_refinement", mask_shards, tmp_path / "c", "--init", str(missing))) == 2
    assert "cannot start from this checkpoint" in capsys.readouterr().err
    assert main(["evaluate", "--checkpoint", str(missing), "--shards", str(plain_shards)]) == 2
    assert "no such checkpoint" in capsys.readouterr().err


def test_a_zero_byte_checkpoint_is_an_error_line(mask_shards, tmp_path, capsys):
    empty = tmp_path / "empty.pth"
    empty.write_bytes(b"")
    assert main(["evaluate", "--checkpoint", str(empty), "--shards", str(mask_shards)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {empty}: cannot load the model: not a readable checkpoint: the file is empty (0 bytes)\n"
    out = tmp_path / "run"
    assert main(train_args("mask_refinement", mask_shards, out, "--init", str(empty))) == 2
    err = capsys.readouterr().err
    assert "cannot start from this checkpoint: not a readable checkpoint: the file is empty" in err
    assert "Traceback" not in err
    assert not out.exists()  # it failed before its work started: no run folder


@pytest.fixture(scope="module")
def depthless_shards(tmp_path_factory):
    """Shards of a dataset without any depth PNG (every target pixel 0), at the checkpoint's size."""
    from helpers.shard_fakes import fake_dataset

    from datagen.cli import main as datagen

    tmp = tmp_path_factory.mktemp("depthless")
    root = fake_dataset(tmp, range(4))
    argv = ["build-shards", "--dataset", str(root), "--sequences", "00", "--out", str(tmp / "shards"), "--no-masks"]
    assert datagen([*argv, "--workers", "0", "--set", "data.target_size=[64,128]"]) == 0
    return tmp / "shards"


@pytest.mark.filterwarnings("ignore:.*hold no (DVSO|GT) depth:UserWarning")
@pytest.mark.parametrize("target", ["gt", "sparse"])
def test_evaluate_without_depth_targets_exits_2_and_writes_no_json(
    full_checkpoint, depthless_shards, target, tmp_path, capsys
):
    path = tmp_path / "eval.json"
    argv = ["evaluate", "--checkpoint", str(full_checkpoint), "--shards", str(depthless_shards), "--json", str(path)]
    assert main([*argv, "--target", target]) == 2
    captured = capsys.readouterr()
    assert "these shards have no depth targets" in captured.err and f"--target {target}" in captured.err
    assert "nan" not in captured.out.lower()
    assert not path.exists()


def test_pointcloud_out_or_preview_naming_a_folder_is_an_error_line(full_checkpoint, mask_shards, tmp_path, capsys):
    folder = tmp_path / "clouds"
    folder.mkdir()
    argv = ["pointcloud", "--checkpoint", str(full_checkpoint), "--shards", str(mask_shards)]
    assert main([*argv, "--out", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: --out {folder} is a folder: give the file to write, e.g. {folder / 'cloud.ply'}\n"
    assert main([*argv, "--out", str(tmp_path / "c.ply"), "--preview", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: --preview {folder} is a folder: give the file to write, e.g. {folder / 'cloud.png'}\n"
    assert list(folder.iterdir()) == [] and not (tmp_path / "c.ply").exists()
