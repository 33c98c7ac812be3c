"""Perceptual error: both backends, shapes, monotonicity, validity, weights."""

import pytest
import torch

from datagen.config import load_pipeline_config
from datagen.stages.perceptual import (
    SSIMPerceptual,
    VGGPerceptual,
    build_perceptual,
)
from monorec import WeightsError
from monorec.ssim import ssim_error

H, W = 32, 64


@pytest.fixture(scope="module")
def vgg() -> VGGPerceptual:
    return VGGPerceptual(random_weights=True, seed=0)


@pytest.fixture(scope="module")
def backends(vgg):
    return {"vgg16": vgg, "ssim": SSIMPerceptual()}


def images(b=1, seed=0):
    g = torch.Generator().manual_seed(seed)
    # Smooth-ish texture: random blobs, upsampled.
    low = torch.rand(b, 3, H // 4, W // 4, generator=g)
    return torch.nn.functional.interpolate(low, size=(H, W), mode="bilinear", align_corners=False)


def all_valid(b):
    return torch.ones(b, 1, H, W, dtype=torch.bool)


@pytest.mark.parametrize("name", ["vgg16", "ssim"])
def test_identical_images_give_zero(backends, name):
    key = images()
    err, ok = backends[name].error(key, key.clone(), all_valid(1))
    assert err.shape == (1, H, W) and err.dtype == torch.float32
    assert ok.shape == (1, H, W) and ok.dtype == torch.bool and ok.all()
    assert err.abs().max() < 1e-4  # float32 rounding of the SSIM sums


@pytest.mark.parametrize("name", ["vgg16", "ssim"])
def test_error_grows_with_perturbation(backends, name):
    key = images()
    noise = torch.randn(1, 3, H, W, generator=torch.Generator().manual_seed(1))
    amplitudes = [0.02, 0.05, 0.1, 0.2]
    warped = torch.cat([(key + a * noise).clamp(0, 1) for a in amplitudes])
    err, ok = backends[name].error(key, warped, all_valid(len(amplitudes)))
    assert err.shape == (4, H, W)
    means = [float(err[i][ok[i]].mean()) for i in range(4)]
    assert all(b > a for a, b in zip(means, means[1:])), means


@pytest.mark.parametrize("name", ["vgg16", "ssim"])
def test_keyframe_broadcast(backends, name):
    key = images()
    warped = torch.cat([images(seed=2), images(seed=3)])
    err1, ok1 = backends[name].error(key, warped, all_valid(2))
    err2, ok2 = backends[name].error(key.expand(2, -1, -1, -1), warped, all_valid(2))
    torch.testing.assert_close(err1, err2)
    assert torch.equal(ok1, ok2)


@pytest.mark.parametrize("name", ["vgg16", "ssim"])
def test_invalid_pixels_never_reach_valid_output(backends, name):
    """Valid output pixels do not depend on what the invalid warp pixels hold."""
    key = images()
    warped = images(seed=4)
    valid = all_valid(1)
    valid[..., :, :10] = False
    valid[..., 20:, 40:] = False
    other = warped.clone()
    other[~valid.expand(-1, 3, -1, -1)] = 0.0  # grid_sample's zeros
    err_a, ok_a = backends[name].error(key, warped, valid)
    err_b, ok_b = backends[name].error(key, other, valid)
    assert torch.equal(ok_a, ok_b)
    assert not ok_a[0, :, :10].any() and ok_a.any()
    torch.testing.assert_close(err_a[ok_a], err_b[ok_b], rtol=1e-5, atol=1e-6)


def test_ssim_validity_is_eroded_by_the_window(backends):
    valid = all_valid(1)
    valid[..., :, :10] = False
    _, ok = backends["ssim"].error(images(), images(seed=5), valid)
    assert not ok[0, :, 10].any() and ok[0, :, 11].all()


def test_vgg_validity_follows_the_receptive_field(vgg):
    assert vgg.receptive_field == 14  # conv1_1..conv2_2 with one pooling
    valid = all_valid(1)
    valid[..., :, :10] = False
    _, ok = vgg.error(images(), images(seed=5), valid)
    first_valid = int(ok[0, H // 2].nonzero()[0])
    # Beyond the invalid band by about half a receptive field (plus the
    # bilinear upsampling of the half-resolution features).
    assert 10 + vgg.receptive_field // 2 <= first_valid <= 10 + vgg.receptive_field
    assert ok[0, :, first_valid:].all()


def test_ssim_matches_monorec_ssim(backends):
    key, warped = images(), images(seed=6)
    err, _ = backends["ssim"].error(key, warped, all_valid(1))
    torch.testing.assert_close(err, ssim_error(warped, key).mean(1))


def test_input_checks(backends):
    vgg = backends["vgg16"]
    with pytest.raises(ValueError, match=r"warped must be \(B, 3, H, W\)"):
        vgg.error(images(), images()[:, :2], all_valid(1))
    with pytest.raises(ValueError, match="valid must be"):
        vgg.error(images(), images(), torch.ones(1, H, W, dtype=torch.bool))
    with pytest.raises(ValueError, match="keyframe must be"):
        vgg.error(torch.cat([images()] * 3), torch.cat([images()] * 2), all_valid(2))
    with pytest.raises(TypeError, match="float"):
        vgg.error((images() * 255).byte(), images(), all_valid(1))
    with pytest.raises(TypeError, match="torch.Tensor"):
        vgg.error(images().numpy(), images(), all_valid(1))


def test_build_from_config_and_thresholds():
    cfg = load_pipeline_config()
    p = build_perceptual(cfg.perceptual, random_weights=True)
    assert isinstance(p, VGGPerceptual) and p.layers == 9
    assert (p.stereo_threshold, p.temporal_threshold) == (12.0, 8.0)
    s = build_perceptual(
        load_pipeline_config(overrides=["perceptual.backend=ssim", "perceptual.ssim.stereo_threshold=0.3"]).perceptual
    )
    assert isinstance(s, SSIMPerceptual) and s.stereo_threshold == 0.3


def test_vgg_weights_from_file_and_missing(tmp_path, monkeypatch, vgg):
    # A file laid out like torchvision's (features.* and classifier.* keys).
    full = VGGPerceptual(layers=31, random_weights=True, seed=0)
    state = {f"features.{k}": v for k, v in full.features.state_dict().items()}
    state["classifier.0.weight"] = torch.zeros(1)
    path = tmp_path / "vgg16.pth"
    torch.save(state, path)
    loaded = VGGPerceptual(weights=path)
    assert loaded.weights_path == path
    key, warped = images(), images(seed=7)
    torch.testing.assert_close(loaded.error(key, warped, all_valid(1))[0], vgg.error(key, warped, all_valid(1))[0])
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))
    with pytest.raises(WeightsError, match=r"vgg16-397923af\.pth.*perceptual\.vgg16\.weights"):
        VGGPerceptual()
    torch.save({"features.0.weight": torch.zeros(1)}, tmp_path / "bad.pth")
    with pytest.raises(WeightsError, match="does not hold ImageNet VGG-16"):
        VGGPerceptual(weights=tmp_path / "bad.pth")


def test_results_can_be_edited_in_place(backends):
    err, ok = backends["ssim"].error(images(), images(seed=8), all_valid(1))
    err[~ok] = 0.0  # not inference tensors
    ok &= err > 0
