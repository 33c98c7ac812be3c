"""Weights resolution: explicit path, torch's hub cache, and the missing-file message."""

from pathlib import Path

import pytest
import torch
from torchvision.models import VGG16_Weights
from torchvision.models.detection import MaskRCNN_ResNet50_FPN_Weights

from base.cli import EXIT_BAD_INPUT, CommandError, run_guarded
from datagen.cli.common import BAD_INPUT
from datagen.config import load_pipeline_config
from datagen.weights import check_weights
from monorec import (
    MASKRCNN_COCO,
    VGG16_IMAGENET,
    WeightsError,
    hub_checkpoint_dir,
    load_into,
    load_state_dict,
    resolve_weights,
)


@pytest.fixture
def hub(tmp_path, monkeypatch) -> Path:
    """An empty torch hub folder for the test."""
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))
    return tmp_path / "hub" / "checkpoints"


def test_file_names_are_torchvisions():
    assert MASKRCNN_COCO.file_name == "maskrcnn_resnet50_fpn_coco-bf2d0c1e.pth"
    assert VGG16_IMAGENET.file_name == "vgg16-397923af.pth"
    assert MaskRCNN_ResNet50_FPN_Weights.COCO_V1.url.endswith("/" + MASKRCNN_COCO.file_name)
    assert VGG16_Weights.IMAGENET1K_V1.url.endswith("/" + VGG16_IMAGENET.file_name)


def test_hub_dir(hub):
    assert hub_checkpoint_dir() == hub


def test_missing_cache_file_message(hub):
    with pytest.raises(WeightsError) as info:
        resolve_weights(MASKRCNN_COCO)
    msg = str(info.value)
    assert str(hub / "maskrcnn_resnet50_fpn_coco-bf2d0c1e.pth") in msg
    assert "instances.maskrcnn.weights" in msg
    assert MaskRCNN_ResNet50_FPN_Weights.COCO_V1.url in msg
    assert "Nothing is downloaded" in msg
    assert isinstance(info.value, CommandError)  # both CLIs map it to exit code 2
    assert info.value.expected == hub / MASKRCNN_COCO.file_name


def test_missing_explicit_file_message(tmp_path, hub):
    with pytest.raises(WeightsError, match=r"perceptual\.vgg16\.weights = .*nope\.pth is not a file"):
        resolve_weights(VGG16_IMAGENET, tmp_path / "nope.pth")


def test_cache_and_explicit_found(tmp_path, hub):
    hub.mkdir(parents=True)
    (hub / VGG16_IMAGENET.file_name).write_bytes(b"x")
    assert resolve_weights(VGG16_IMAGENET) == hub / VGG16_IMAGENET.file_name
    own = tmp_path / "mine.pth"
    own.write_bytes(b"x")
    assert resolve_weights(VGG16_IMAGENET, str(own)) == own


def test_check_weights_per_backend(hub):
    classical = load_pipeline_config(Path(__file__).resolve().parents[2] / "configs" / "classical.yaml")
    assert check_weights(classical.instances, classical.perceptual) == {}
    paper = load_pipeline_config()
    with pytest.raises(WeightsError, match="Mask R-CNN"):
        check_weights(paper.instances, paper.perceptual)
    hub.mkdir(parents=True)
    (hub / MASKRCNN_COCO.file_name).write_bytes(b"x")
    with pytest.raises(WeightsError, match="VGG-16"):
        check_weights(paper.instances, paper.perceptual)


def test_cli_exit_code(hub):
    def command(args):
        resolve_weights(MASKRCNN_COCO)

    assert run_guarded(command, None, bad_input=BAD_INPUT) == EXIT_BAD_INPUT


def test_load_state_dict_and_errors(tmp_path):
    module = torch.nn.Linear(2, 3)
    path = tmp_path / "w.pth"
    torch.save({"state_dict": module.state_dict()}, path)
    state = load_state_dict(path, VGG16_IMAGENET)
    other = torch.nn.Linear(2, 3)
    load_into(other, state, VGG16_IMAGENET, path)
    assert torch.equal(other.weight, module.weight)
    with pytest.raises(WeightsError, match="does not hold ImageNet VGG-16 weights"):
        load_into(torch.nn.Linear(4, 3), state, VGG16_IMAGENET, path)
    bad = tmp_path / "bad.pth"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(WeightsError, match="cannot read"):
        load_state_dict(bad, VGG16_IMAGENET)
    torch.save([1, 2], tmp_path / "list.pth")
    with pytest.raises(WeightsError, match="not a state dict"):
        load_state_dict(tmp_path / "list.pth", VGG16_IMAGENET)
