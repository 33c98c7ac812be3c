"""The model library's own config sections: the cost volume and the runtime (device, seed, offline).

The loader is :mod:`base.config`; training's sections are in
:mod:`monorec.training.config`, the pipeline's in ``datagen.config``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from base import setting


@dataclass(frozen=True)
class CostVolumeConfig:
    """The cost volume of the paper (eq. 2-4)."""

    inv_depth_min_max: tuple[float, float] = setting((0.33, 0.0025), "inverse depth range (1/m): nearest, farthest")
    depth_steps: int = setting(32, "depth samples, uniform in inverse depth", ge=2, le=256)
    alpha: float = setting(10.0, "sharpness of the multi-frame weights w_t' (eq. 4)", gt=0)
    patch_size: int = setting(3, "SSIM patch size", ge=3, le=3)

    def check(self) -> list[tuple[str, str]]:
        """Errors beyond the per-key bounds: ``(key, message)`` pairs, empty when the section is valid."""
        near, far = self.inv_depth_min_max
        if not (near > far > 0):
            return [("inv_depth_min_max", f"needs near > far > 0 (inverse depths), got {list(self.inv_depth_min_max)}")]
        return []


@dataclass(frozen=True)
class RuntimeConfig:
    """Device, random seed and downloads of a run."""

    device: Literal["auto", "cpu", "cuda"] = setting("auto", "auto = cuda when available")
    seed: int = setting(0, "seed for anything random", ge=0)
    offline: bool = setting(
        False,
        "never download pretrained weights: a file missing from torch's hub cache stops the command before any "
        "work (exit 2); --offline or MONOREC_OFFLINE=1 set it too; not part of the config hash",
        hashed=False,
    )
