"""ResNet-18 encoder: feature shapes, input normalisation, ImageNet weight loading (offline here)."""

from __future__ import annotations

import pytest
import torch

from monorec.resnet_encoder import IMAGENET_RESNET18_FILE, ResnetEncoder, imagenet_resnet18_path
from monorec.weights import RESNET18_IMAGENET, WeightsError


def test_feature_shapes_and_official_parameter_names():
    torch.manual_seed(0)
    enc = ResnetEncoder().eval()
    feats = enc(torch.rand(1, 3, 64, 128))
    assert [tuple(f.shape) for f in feats] == [
        (1, 64, 32, 64),
        (1, 64, 16, 32),
        (1, 128, 8, 16),
        (1, 256, 4, 8),
        (1, 512, 2, 4),
    ]
    names = [n for n, _ in enc.named_parameters()]
    assert names[0] == "encoder.conv1.weight" and "encoder.fc.weight" in names


def test_input_normalisation_is_the_official_one():
    torch.manual_seed(0)
    enc = ResnetEncoder().eval()
    image = torch.rand(1, 3, 32, 32)
    net = enc.encoder
    expected = net.relu(net.bn1(net.conv1((image - 0.45) / 0.225)))
    torch.testing.assert_close(enc(image)[0], expected)


def test_missing_imagenet_weights_name_the_file_and_place(tmp_path, monkeypatch):
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))
    with pytest.raises(WeightsError) as error:  # offline (tests/conftest.py): nothing is fetched
        ResnetEncoder(pretrained=True)
    assert IMAGENET_RESNET18_FILE in str(error.value) and str(tmp_path / "hub" / "checkpoints") in str(error.value)
    with pytest.raises(WeightsError, match="nothing.pth"):
        ResnetEncoder(pretrained=tmp_path / "nothing.pth")


def test_imagenet_weights_load_from_cache_or_path(tmp_path, monkeypatch):
    torch.manual_seed(1)
    source = ResnetEncoder().encoder.state_dict()
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path))
    imagenet_resnet18_path().parent.mkdir(parents=True)
    torch.save(source, imagenet_resnet18_path())
    for pretrained in (True, imagenet_resnet18_path()):
        loaded = ResnetEncoder(pretrained=pretrained).encoder.state_dict()
        assert all(torch.equal(loaded[k], v) for k, v in source.items())


def test_file_name_is_torchvisions():
    assert RESNET18_IMAGENET.file_name == IMAGENET_RESNET18_FILE
    assert RESNET18_IMAGENET.url == "https://download.pytorch.org/models/" + IMAGENET_RESNET18_FILE


def test_default_encoder_reads_no_weights(tmp_path, monkeypatch):
    # MonoRecModel() and checkpoint loaders build ResnetEncoder() with pretrained=False: no file, no download.
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))
    monkeypatch.delenv("MONOREC_OFFLINE")
    monkeypatch.setattr(torch.hub, "download_url_to_file", lambda *a, **k: pytest.fail("downloaded"))
    ResnetEncoder()
    assert not (tmp_path / "hub").exists()


def test_weights_of_another_model_are_refused(tmp_path):
    path = tmp_path / "other.pth"
    torch.save(torch.nn.Linear(2, 3).state_dict(), path)
    with pytest.raises(WeightsError, match="does not hold ImageNet ResNet-18 weights"):
        ResnetEncoder(pretrained=path)
