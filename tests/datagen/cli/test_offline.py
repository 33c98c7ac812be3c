"""`--offline` (runtime.offline): a weights file missing from the cache is exit 2 before any work, nothing written."""

from __future__ import annotations

import pytest
import torch
from helpers.mask_cli import build

from datagen.cli import main
from monorec.weights import OFFLINE_ENV

WEIGHTS = ["--set", "instances.backend=maskrcnn", "--set", "perceptual.backend=vgg16"]


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    """An empty torch home; downloads on (so only the switch under test keeps them off), any download fails."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    monkeypatch.delenv(OFFLINE_ENV)
    monkeypatch.setattr(torch.hub, "download_url_to_file", lambda *a, **k: pytest.fail("downloaded"))
    return tmp_path / "torch" / "hub" / "checkpoints"


@pytest.mark.parametrize("switch", [["--offline"], ["--set", "runtime.offline=true"]])
def test_build_masks_offline_with_an_empty_cache(small_synth, tmp_path, capsys, empty_cache, switch):
    out = tmp_path / "out"
    assert build(small_synth, out, *WEIGHTS, *switch) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: COCO Mask R-CNN (ResNet-50 FPN) weights not found: expected ")
    assert str(empty_cache / "maskrcnn_resnet50_fpn_coco-bf2d0c1e.pth") in err and f"into {empty_cache} " in err
    assert "runtime.offline: true" in err and "--set instances.maskrcnn.weights=PATH" in err
    assert not out.exists()


def test_the_environment_switch_reaches_build_masks(small_synth, tmp_path, capsys, empty_cache, monkeypatch):
    monkeypatch.setenv(OFFLINE_ENV, "1")
    out = tmp_path / "out"
    assert build(small_synth, out, "--set", "perceptual.backend=vgg16") == 2
    assert "vgg16-397923af.pth" in capsys.readouterr().err
    assert not out.exists()


def test_demo_offline_stops_before_rendering(tmp_path, capsys, empty_cache):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--offline", *WEIGHTS]) == 2
    assert "maskrcnn_resnet50_fpn_coco-bf2d0c1e.pth" in capsys.readouterr().err
    assert not out.exists()


def test_demo_offline_adds_the_switch_to_the_printed_command(tmp_path, capsys):
    small = ["--set", "demo.frames=4", "--set", "demo.size=[64,128]", "--set", "data.target_size=[64,128]"]
    assert main(["demo", "--out", str(tmp_path / "demo"), "--offline", *small]) == 0  # demo.yaml needs no weights
    command = capsys.readouterr().out.rstrip().splitlines()[-1]
    assert command.lstrip().startswith("monorec train ") and command.endswith(" --offline")
