"""Training-time augmentations of MonoRecModel (official ``augmentation`` option).

They run inside the forward pass, after the cost volume is computed, because
they must transform the cost volumes with the images:

* ``"depth"``: each sample is flipped horizontally with probability 0.5; the
  predictions are flipped back afterwards.
* ``"mask"``: each sample gets a random resized crop (area 0.8-1.0 of the image,
  aspect ratio 1.9-2.1, resized back to H x W) and a random horizontal flip;
  ``mvobj_mask`` is re-binarised and becomes ``target``. Nothing is reverted.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F


def _flip_where(x: torch.Tensor, flags: torch.Tensor) -> torch.Tensor:
    return torch.where(flags.view(-1, *[1] * (x.dim() - 1)), x.flip(-1), x)


class DepthAugmentation:
    """Random per-sample horizontal flips, undone on the outputs."""

    APPLY_KEYS = ("keyframe", "cost_volume", "mvobj_mask")
    REVERT_KEYS = ("keyframe", "cost_volume", "cv_mask", "mvobj_mask")

    def __init__(self) -> None:
        self.flags: torch.Tensor | None = None

    def apply(self, out: dict) -> None:
        """Draw a flip per sample and flip the images, the cost volumes and the mask in ``out`` in place.

        Args:
            out: the forward pass's work dict; ``out["keyframe"]`` is (B, 3, H, W).
        """
        self.flags = torch.rand(out["keyframe"].shape[0]) < 0.5
        self._flip(out, self.APPLY_KEYS)

    def revert(self, out: dict) -> None:
        """Flip back, in place, what :meth:`apply` flipped and the predictions made since."""
        self._flip(out, self.REVERT_KEYS)
        if "predicted_inverse_depths" in out:
            out["predicted_inverse_depths"] = [_flip_where(x, self._on(x)) for x in out["predicted_inverse_depths"]]

    def _flip(self, out: dict, keys) -> None:
        for key in keys:
            if key in out:
                out[key] = _flip_where(out[key], self._on(out[key]))
        if "single_frame_cvs" in out:
            out["single_frame_cvs"] = [_flip_where(x, self._on(x)) for x in out["single_frame_cvs"]]

    def _on(self, x: torch.Tensor) -> torch.Tensor:
        return self.flags.to(x.device)


class MaskAugmentation:
    """Random per-sample resized crop and horizontal flip of images, volumes and mask."""

    KEYS = ("keyframe", "stereoframe", "mvobj_mask", "cost_volume")
    LIST_KEYS = ("frames", "single_frame_cvs")

    def __init__(self, scale=(0.8, 1.0), ratio=(1.9, 2.1)) -> None:
        self.scale, self.ratio = scale, ratio

    def apply(self, out: dict) -> None:
        """Crop, resize and flip the images, cost volumes and mask of ``out`` in place.

        The mask is re-binarised (> 0.5) and also stored as ``out["target"]``.

        Args:
            out: the forward pass's work dict; ``out["mvobj_mask"]`` is (B, 1, H, W).
        """
        b, _, h, w = out["mvobj_mask"].shape
        theta = self._random_affine(b, h, w).to(out["mvobj_mask"].device)
        grid = F.affine_grid(theta, [b, 1, h, w], align_corners=True)
        warp = lambda x: F.grid_sample(x, grid.to(x.dtype), mode="bilinear", padding_mode="zeros", align_corners=True)
        for key in self.KEYS:
            if key in out:
                out[key] = warp(out[key])
        for key in self.LIST_KEYS:
            if key in out:
                out[key] = [warp(x) for x in out[key]]
        out["mvobj_mask"] = (out["mvobj_mask"] > 0.5).to(torch.float32)
        out["target"] = out["mvobj_mask"]

    def revert(self, out: dict) -> None:
        """Nothing to undo: the crops also apply to the target."""
        pass

    def _random_affine(self, b: int, h: int, w: int) -> torch.Tensor:
        """(B, 2, 3) maps from output to input normalised coordinates."""
        theta = torch.zeros(b, 2, 3)
        for i in range(b):  # a handful of scalars per sample
            crop_w, crop_h = w, h
            for _ in range(10):
                area = h * w * float(torch.empty(1).uniform_(*self.scale))
                aspect = math.exp(float(torch.empty(1).uniform_(math.log(self.ratio[0]), math.log(self.ratio[1]))))
                cw, ch = math.sqrt(area * aspect), math.sqrt(area / aspect)
                if cw <= w and ch <= h:
                    crop_w, crop_h = cw, ch
                    break
            x0 = float(torch.empty(1).uniform_(0, w - crop_w))
            y0 = float(torch.empty(1).uniform_(0, h - crop_h))
            flip = -1.0 if bool(torch.rand(1) < 0.5) else 1.0
            # Crop box [x0, x0 + crop_w] in pixels -> normalised centre and half-size.
            theta[i, 0, 0] = flip * crop_w / w
            theta[i, 0, 2] = (2 * x0 + crop_w) / w - 1
            theta[i, 1, 1] = crop_h / h
            theta[i, 1, 2] = (2 * y0 + crop_h) / h - 1
        return theta


def make_augmentation(name: str | None):
    """The augmenter of the official ``augmentation`` option (None/"none": none)."""
    if name in (None, "none"):
        return None
    if name == "depth":
        return DepthAugmentation()
    if name == "mask":
        return MaskAugmentation()
    raise ValueError(f"unknown augmentation {name!r}: use None, 'depth' or 'mask'")
