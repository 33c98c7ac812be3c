"""Instances stage, ``maskrcnn`` backend: torchvision Mask R-CNN (ResNet-50 FPN, COCO).

The model is built with ``weights=None, weights_backbone=None`` (nothing is
ever downloaded) and loaded from the file :func:`monorec.weights.resolve_weights`
found. Only movable COCO classes, chosen by name, are kept.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional, Sequence, Union

import numpy as np
import torch
from torchvision.models.detection import MaskRCNN_ResNet50_FPN_Weights, maskrcnn_resnet50_fpn

from datagen.config import InstancesConfig
from datagen.stages.types import Instances
from monorec import MASKRCNN_COCO, load_into, load_state_dict, resolve_weights

# COCO category names indexed by the model's label ids (0 = background, "N/A"
# for ids COCO leaves unused); part of torchvision's metadata, no download.
COCO_CATEGORIES: tuple[str, ...] = tuple(MaskRCNN_ResNet50_FPN_Weights.COCO_V1.meta["categories"])
COCO_NUM_CLASSES = len(COCO_CATEGORIES)  # 91, the head size of the COCO checkpoint
UNUSED_CATEGORY = "N/A"
BACKGROUND_CATEGORY = "__background__"


def coco_category_ids(names: Sequence[str]) -> dict[int, str]:
    """Map COCO class names to the model's label ids.

    Args:
        names: class names as COCO spells them (``"person"``, ``"car"``, ...).

    Returns:
        label id -> name, in the order of ``names``.

    Raises:
        ValueError: an unknown name (the message lists the valid ones).
    """
    index = {name: i for i, name in enumerate(COCO_CATEGORIES) if name not in (UNUSED_CATEGORY, BACKGROUND_CATEGORY)}
    unknown = [n for n in names if n not in index]
    if unknown:
        raise ValueError(
            f"unknown COCO class name(s) {unknown} in instances.maskrcnn.classes; valid names: "
            + ", ".join(sorted(index))
        )
    return {index[n]: n for n in names}


class MaskRCNNInstances:
    """Mask R-CNN instance masks of movable classes, batched over keyframes.

    Args:
        classes: COCO class names to keep.
        score_threshold: detections with a score at or below this are dropped
            (torchvision's ``box_score_thresh``, strict).
        mask_threshold: a pixel belongs to an instance when its mask probability
            is above this.
        min_pixels: instances with fewer pixels (at the image size) are dropped.
        batch_size: images per forward pass.
        min_size, max_size: torchvision's internal resize of the input (the
            masks come back at the input size).
        detections_per_image: detections kept per image, all classes, best
            first, before the class filter (torchvision's ``box_detections_per_img``).
        weights: the COCO weights file; ``None`` resolves it from torch's hub
            cache (:func:`monorec.weights.resolve_weights`).
        device: where the model runs (``"cpu"``, ``"cuda"``, ``torch.device``).
        random_weights: build with randomly initialised weights and load no
            file. For plumbing tests and speed benchmarks only: the detections
            are meaningless (the cost of a forward pass does not depend on the
            weights).
        seed: seed of the random initialisation (``random_weights`` only).

    Raises:
        WeightsError: the weights file is missing or does not fit the model.
        ValueError: an unknown class name.
    """

    def __init__(
        self,
        classes: Sequence[str],
        *,
        score_threshold: float,
        mask_threshold: float,
        min_pixels: int = 1,
        batch_size: int = 4,
        min_size: int = 800,
        max_size: int = 1333,
        detections_per_image: int = 100,
        weights: Union[str, Path, None] = None,
        device: Union[str, torch.device] = "cpu",
        random_weights: bool = False,
        seed: int = 0,
    ):
        if batch_size < 1 or min_pixels < 1:
            raise ValueError(f"batch_size and min_pixels must be >= 1, got {batch_size}, {min_pixels}")
        self.class_ids: dict[int, str] = coco_category_ids(classes)
        self.score_threshold = float(score_threshold)
        self.mask_threshold = float(mask_threshold)
        self.min_pixels = int(min_pixels)
        self.batch_size = int(batch_size)
        self.device = torch.device(device)
        path = None if random_weights else resolve_weights(MASKRCNN_COCO, weights)
        # The random initialisation draws from torch's global generator; fork it
        # so building a model does not change the caller's random stream.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            model = maskrcnn_resnet50_fpn(
                weights=None,
                weights_backbone=None,
                num_classes=COCO_NUM_CLASSES,
                box_score_thresh=self.score_threshold,
                box_detections_per_img=detections_per_image,
                min_size=min_size,
                max_size=max_size,
            )
        if path is not None:
            load_into(model, load_state_dict(path, MASKRCNN_COCO), MASKRCNN_COCO, path)
        self.weights_path: Optional[Path] = path
        self.model = model.eval().to(self.device)

    @classmethod
    def from_config(
        cls,
        instances: InstancesConfig,
        device: Union[str, torch.device] = "cpu",
        random_weights: bool = False,
        seed: int = 0,
    ) -> "MaskRCNNInstances":
        """Build from the ``instances`` config section."""
        c = instances.maskrcnn
        return cls(
            c.classes,
            score_threshold=c.score_threshold,
            mask_threshold=c.mask_threshold,
            min_pixels=instances.min_pixels,
            batch_size=c.batch_size,
            min_size=c.min_size,
            max_size=c.max_size,
            detections_per_image=c.detections_per_image,
            weights=c.weights,
            device=device,
            random_weights=random_weights,
            seed=seed,
        )

    def __call__(self, images: Sequence[np.ndarray]) -> list[Instances]:
        """Instances of each image.

        Args:
            images: keyframes, each (H, W, 3) uint8 RGB (sizes may differ).

        Returns:
            One :class:`Instances` per image: masks (N, H, W) bool at the image
            size, COCO class names, scores (N,) float32 in descending order, ids
            1..N.
        """
        tensors = [_to_tensor(img, i) for i, img in enumerate(images)]
        out: list[Instances] = []
        with torch.inference_mode():
            for start in range(0, len(tensors), self.batch_size):
                batch = [t.to(self.device) for t in tensors[start : start + self.batch_size]]
                for image, det in zip(batch, self.model(batch)):
                    out.append(self._select(det, image.shape[-2:]))
        return out

    def _select(self, det: Mapping[str, torch.Tensor], hw: torch.Size) -> Instances:
        """Keep movable classes above the thresholds, as numpy."""
        labels = det["labels"]
        wanted = torch.tensor(sorted(self.class_ids), device=labels.device)
        keep = torch.isin(labels, wanted) & (det["scores"] > self.score_threshold)
        masks = det["masks"][keep, 0] > self.mask_threshold  # (N, H, W), probabilities at the input size
        keep_big = masks.flatten(1).sum(1) >= self.min_pixels
        masks, labels, scores = masks[keep_big], labels[keep][keep_big], det["scores"][keep][keep_big]
        h, w = int(hw[0]), int(hw[1])
        if len(labels) == 0:
            return Instances.empty(h, w)
        return Instances(
            masks=masks.cpu().numpy(),
            classes=tuple(self.class_ids[int(i)] for i in labels.cpu()),
            scores=scores.cpu().numpy().astype(np.float32),
            ids=np.arange(1, len(labels) + 1, dtype=np.int64),
        )


def _to_tensor(image: np.ndarray, index: int) -> torch.Tensor:
    """(H, W, 3) uint8 -> (3, H, W) float32 in [0, 1], torchvision's detection input."""
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        shape = getattr(image, "shape", None)
        dtype = getattr(image, "dtype", type(image).__name__)
        raise ValueError(f"image {index}: expected (H, W, 3) uint8 RGB, got shape {shape} dtype {dtype}")
    # A copy: reader arrays may be read-only views (torch warns on wrapping them).
    return torch.from_numpy(np.array(image, dtype=np.uint8, copy=True)).permute(2, 0, 1).float().div_(255.0)
