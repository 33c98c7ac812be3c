"""Mask R-CNN instances: plumbing with random weights, class mapping, selection, weights errors."""

import numpy as np
import pytest
import torch

from datagen.config import load_pipeline_config
from datagen.stages.instances_maskrcnn import COCO_CATEGORIES, MaskRCNNInstances, coco_category_ids
from monorec import WeightsError

# A small internal size, below the test images: the masks are scaled back up to them.
TINY = dict(min_size=32, max_size=64)
# The mask head runs once per detection and dominates a CPU forward pass:
# random weights with score threshold 0 give ~80 detections per image, and a
# handful exercise the same mask path.
FEW_DETECTIONS = 8


ALL_CLASSES = tuple(sorted(set(COCO_CATEGORIES) - {"__background__", "N/A"}))


def build(classes, **kw) -> MaskRCNNInstances:
    # Random weights give arbitrary detections (often of classes no street
    # holds); a score threshold of 0 keeps them so the mask path is exercised.
    kw = {"score_threshold": 0.0, "mask_threshold": 0.5, "random_weights": True, "seed": 0, **TINY, **kw}
    return MaskRCNNInstances(classes, **kw)


@pytest.fixture(scope="module")
def model() -> MaskRCNNInstances:
    return build(("person", "car", "bus"))


@pytest.fixture(scope="module")
def tiny_images():
    rng = np.random.default_rng(0)
    return [rng.integers(0, 256, (64, 128, 3), dtype=np.uint8), rng.integers(0, 256, (48, 96, 3), dtype=np.uint8)]


def test_class_name_mapping():
    assert coco_category_ids(["person", "car"]) == {1: "person", 3: "car"}
    ids = coco_category_ids(["person", "bicycle", "car", "motorcycle", "bus", "train", "truck"])
    assert list(ids) == [1, 2, 3, 4, 6, 7, 8]
    assert len(COCO_CATEGORIES) == 91 and COCO_CATEGORIES[3] == "car"
    with pytest.raises(ValueError, match="unknown COCO class name.*'cars'.*valid names: .*airplane"):
        coco_category_ids(["cars"])
    with pytest.raises(ValueError):
        coco_category_ids(["N/A"])


def test_random_weight_plumbing(tiny_images):
    everything = build(ALL_CLASSES, batch_size=2, detections_per_image=FEW_DETECTIONS)
    out = everything(tiny_images)
    assert len(out) == 2
    for inst, img in zip(out, tiny_images):
        n = len(inst)
        assert 0 < n <= FEW_DETECTIONS, "random weights with score_threshold 0 should detect something"
        assert inst.masks.shape == (n, *img.shape[:2]) and inst.masks.dtype == bool
        assert inst.scores.dtype == np.float32 and np.all(np.diff(inst.scores) <= 0)
        assert inst.ids.dtype == np.int64 and inst.ids.tolist() == list(range(1, n + 1))
        assert all(m.sum() >= 1 for m in inst.masks)

    # Same seed, same weights: keeping two of the detected classes keeps exactly
    # their detections, in the same order.
    seen = sorted(set(out[0].classes))[:2]
    some = build(tuple(seen), batch_size=2, detections_per_image=FEW_DETECTIONS)(tiny_images)
    assert 0 < sum(map(len, some)) < sum(map(len, out)), "the class filter should keep some and drop some"
    for inst, full in zip(some, out):
        keep = [i for i, c in enumerate(full.classes) if c in seen]
        assert inst.classes == tuple(full.classes[i] for i in keep)
        np.testing.assert_array_equal(inst.masks, full.masks[keep])
        np.testing.assert_allclose(inst.scores, full.scores[keep], rtol=1e-5)


def test_selection_logic(model):
    h, w = 4, 6
    probs = torch.zeros(4, 1, h, w)
    probs[0, 0, :2, :2] = 0.9  # person, kept
    probs[1, 0, :, :] = 0.9  # label 5 (airplane), not movable
    probs[2, 0, 0, 0] = 0.4  # car, no pixel above the mask threshold: dropped
    probs[3, 0, 1:, 1:] = 0.6  # bus, kept
    det = {"labels": torch.tensor([1, 5, 3, 6]), "scores": torch.tensor([0.9, 0.8, 0.7, 0.6]), "masks": probs}
    inst = model._select(det, torch.Size([h, w]))
    assert inst.classes == ("person", "bus")
    assert inst.masks.sum(axis=(1, 2)).tolist() == [4, 15]
    assert inst.ids.tolist() == [1, 2]
    np.testing.assert_allclose(inst.scores, [0.9, 0.6])
    none = model._select({k: v[1:2] for k, v in det.items()}, torch.Size([h, w]))
    assert len(none) == 0 and none.masks.shape == (0, h, w)


def test_class_filter_and_thresholds():
    strict = MaskRCNNInstances(
        ("car",), score_threshold=0.99, mask_threshold=0.5, min_pixels=5, random_weights=True, **TINY
    )
    h, w = 4, 6
    probs = torch.ones(3, 1, h, w)
    probs[2, 0, :, 1:] = 0  # 4 pixels: below min_pixels
    det = {"labels": torch.tensor([3, 3, 3]), "scores": torch.tensor([0.995, 0.5, 0.999]), "masks": probs}
    inst = strict._select(det, torch.Size([h, w]))
    assert inst.classes == ("car",) and inst.scores.tolist() == [pytest.approx(0.995)]


def test_from_config_and_bad_input():
    cfg = load_pipeline_config(overrides=["instances.maskrcnn.min_size=64", "instances.maskrcnn.max_size=128"])
    m = MaskRCNNInstances.from_config(cfg.instances, device="cpu", random_weights=True)
    assert m.class_ids == {1: "person", 2: "bicycle", 3: "car", 4: "motorcycle", 6: "bus", 7: "train", 8: "truck"}
    with pytest.raises(ValueError, match=r"image 0: expected \(H, W, 3\) uint8"):
        m([np.zeros((64, 128, 3), np.float32)])
    assert m([]) == []


def test_missing_weights_message(tmp_path, monkeypatch):
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path))
    with pytest.raises(WeightsError, match=r"maskrcnn_resnet50_fpn_coco-bf2d0c1e\.pth.*instances\.maskrcnn\.weights"):
        MaskRCNNInstances(("car",), score_threshold=0.5, mask_threshold=0.5, **TINY)


def test_wrong_weights_file(tmp_path):
    path = tmp_path / "not_maskrcnn.pth"
    torch.save(torch.nn.Linear(2, 2).state_dict(), path)
    with pytest.raises(WeightsError, match="does not hold COCO Mask R-CNN"):
        MaskRCNNInstances(("car",), score_threshold=0.5, mask_threshold=0.5, weights=path, **TINY)


def test_random_init_leaves_global_rng_alone():
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    MaskRCNNInstances(("car",), score_threshold=0.5, mask_threshold=0.5, random_weights=True, **TINY)
    assert torch.equal(torch.rand(3), expected)
