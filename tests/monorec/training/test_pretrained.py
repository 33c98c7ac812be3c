"""The training encoder: ImageNet by default in every config, `none` with a warning, the old values, offline."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from helpers.train_fakes import CONFIGS, SMOKE

from base.config import ConfigError, config_hash, load_config
from monorec.cli import main
from monorec.config import RuntimeConfig
from monorec.training.config import TrainConfig, load_train_config
from monorec.training.pretrained import HUB_DEPRECATED, encoder_weights
from monorec.training.run import build_model
from monorec.weights import OFFLINE_ENV, WeightsError

TRAIN_CONFIGS = sorted((CONFIGS / "train").rglob("*.yaml"))
STEP = ("trainer.max_steps=1", "trainer.steps_per_epoch=1", "trainer.monitor=loss")
pytestmark = pytest.mark.usefixtures("one_thread")


def _train_argv(shards: Path, out: Path, *extra: str) -> list[str]:
    sets = [x for item in (*SMOKE, *STEP) for x in ("--set", item)]
    config = str(CONFIGS / "train" / "depth_bootstrap.yaml")
    return ["train", "--config", config, "--shards", str(shards), "--out", str(out), *sets, *extra]


@pytest.fixture
def empty_cache(tmp_path, monkeypatch) -> Path:
    """An empty torch home; downloads on, but any download fails the test."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    monkeypatch.delenv(OFFLINE_ENV)
    monkeypatch.setattr(torch.hub, "download_url_to_file", lambda *a, **k: pytest.fail("downloaded"))
    return tmp_path / "torch" / "hub" / "checkpoints"


def test_the_default_is_imagenet():
    assert TrainConfig().model.pretrained_resnet == "imagenet" and TrainConfig().model.freeze_resnet
    assert TrainConfig().runtime.offline is False


@pytest.mark.parametrize("path", TRAIN_CONFIGS, ids=lambda p: str(p.relative_to(CONFIGS)))
def test_every_training_config_resolves_to_imagenet_weights(path, torch_cache):
    assert len(TRAIN_CONFIGS) == 8  # configs/train/*.yaml and configs/train/paper/*.yaml
    cfg = load_train_config(path)
    assert cfg.model.pretrained_resnet == "imagenet"
    assert encoder_weights(cfg) == torch_cache / "resnet18-f37072fd.pth"


def test_the_encoder_holds_the_cached_file(torch_cache):
    cfg = load_train_config(CONFIGS / "train" / "depth_bootstrap.yaml")
    model = build_model(cfg)
    cached = torch.load(torch_cache / "resnet18-f37072fd.pth", weights_only=True)
    encoder = model._feature_extractor.encoder.state_dict()
    assert encoder.keys() == cached.keys() and all(torch.equal(encoder[k], v) for k, v in cached.items())
    assert not any(p.requires_grad for p in model._feature_extractor.parameters())  # model.freeze_resnet


def test_none_is_a_random_encoder_with_a_warning(torch_cache):
    cfg = load_train_config(CONFIGS / "train" / "depth_bootstrap.yaml", ["model.pretrained_resnet=none"])
    lines: list[str] = []
    model = build_model(cfg, lines.append)
    (warning,) = lines
    assert warning.startswith("WARNING: model.pretrained_resnet: none") and "RANDOM" in warning
    assert "paper" in warning and "ImageNet" in warning and "model.freeze_resnet" in warning
    cached = torch.load(torch_cache / "resnet18-f37072fd.pth", weights_only=True)
    assert not torch.equal(model._feature_extractor.encoder.conv1.weight, cached["conv1.weight"])


def test_a_file_and_a_missing_file(tmp_path, torch_cache):
    torch.manual_seed(3)
    own = tmp_path / "encoder.pth"
    torch.save(build_model(TrainConfig()).state_dict(), own)  # wrong keys: a whole model, not a ResNet
    with pytest.raises(WeightsError, match="does not hold ImageNet ResNet-18 weights"):
        build_model(load_train_config(None, [f"model.pretrained_resnet={own}"]))
    torch.save(torch.load(torch_cache / "resnet18-f37072fd.pth", weights_only=True), own)
    assert encoder_weights(load_train_config(None, [f"model.pretrained_resnet={own}"])) == own
    with pytest.raises(WeightsError, match=r"model\.pretrained_resnet = .*gone\.pth is not a file"):
        encoder_weights(load_train_config(None, [f"model.pretrained_resnet={tmp_path / 'gone.pth'}"]))


def test_old_values_hub_is_deprecated_null_is_refused(tmp_path, torch_cache):
    lines: list[str] = []
    cfg = load_train_config(None, ["model.pretrained_resnet=hub"])
    assert encoder_weights(cfg, lines.append) == torch_cache / "resnet18-f37072fd.pth"
    assert lines == [HUB_DEPRECATED] and "deprecated" in lines[0] and "imagenet" in lines[0]
    with pytest.raises(ConfigError, match=r"model\.pretrained_resnet: null is no longer accepted.*imagenet.*none"):
        load_train_config(None, ["model.pretrained_resnet=null"])
    old = tmp_path / "old.yaml"
    old.write_text("model:\n  pretrained_resnet: null\n")
    with pytest.raises(ConfigError, match=r"old\.yaml: model\.pretrained_resnet: null is no longer accepted"):
        load_train_config(old)


def test_the_offline_switch_is_not_part_of_the_config_hash():
    online, offline = (load_config(RuntimeConfig, None, [f"offline={v}"]) for v in ("false", "true"))
    assert offline.offline and config_hash(online) == config_hash(offline) == config_hash(RuntimeConfig())
    assert config_hash(RuntimeConfig(seed=1)) != config_hash(RuntimeConfig())


@pytest.mark.parametrize("switch", [("--offline",), ("--set", "runtime.offline=true")])
def test_train_offline_with_an_empty_cache_exits_2_before_any_work(switch, plain_shards, empty_cache, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(_train_argv(plain_shards, out, *switch)) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ImageNet ResNet-18 weights not found: expected ")
    assert str(empty_cache / "resnet18-f37072fd.pth") in err and "runtime.offline" in err
    assert "--set model.pretrained_resnet=PATH" in err and "Traceback" not in err
    assert not out.exists()  # nothing written under --out, not even the folder


def test_train_with_none_warns_at_start_and_after_the_run(plain_shards, empty_cache, tmp_path, capsys):
    # A random encoder needs no file: it trains offline on an empty cache.
    out = tmp_path / "run"
    assert main(_train_argv(plain_shards, out, "--offline", "--set", "model.pretrained_resnet=none")) == 0
    captured = capsys.readouterr()
    assert captured.err.startswith("WARNING: model.pretrained_resnet: none")
    assert captured.out.rstrip().splitlines()[-1].startswith("WARNING       random encoder")
    assert "pretrained_resnet: none" in (out / "config.yaml").read_text()
    # A checkpoint carries its encoder: predict and evaluate read no weights file and fetch nothing.
    checkpoint = ["--checkpoint", str(out / "model_best.pth"), "--shards", str(plain_shards), "--workers", "0"]
    assert main(["evaluate", *checkpoint, "--device", "cpu"]) == 0
    assert main(["predict", *checkpoint, "--device", "cpu", "--out", str(tmp_path / "pred")]) == 0
    assert not empty_cache.exists()
