"""The images and cameras one keyframe's depth and moving stages look at.

:class:`KeyframeViews` bundles the keyframe t, its temporal frames t' and its
stereo frame, all at the target size, with their poses. The mask pipeline's
reading edge (:mod:`datagen.masks.pipeline`) fills it from a
:class:`~datagen.readers.SequenceReader`; the stages only compute on it.

Also here: the two image conventions the stages need as tensors
(:func:`network_image`, the cost volume's [-0.5, 0.5], and :func:`unit_image`,
the perceptual errors' [0, 1]) and the poses as batched tensors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Union

import numpy as np

if TYPE_CHECKING:
    import torch

UINT8_MAX = 255.0
NETWORK_SHIFT = 0.5  # docs/design.md: the network takes uint8/255 - 0.5
Device = Union[str, "torch.device"]


@dataclass(frozen=True)
class KeyframeViews:
    """A keyframe with its temporal frames and its stereo frame.

    Attributes:
        frame_id: the keyframe's id.
        keyframe: (H, W, 3) uint8 RGB, left camera at t.
        pose: (4, 4) float32 camera-to-world of the keyframe.
        intrinsics: (4, 4) float32 intrinsics (pixels of the target size),
            shared by every view (KITTI rectified, one camera model).
        stereo: (H, W, 3) uint8 RGB of the right camera at t.
        stereo_transform: (4, 4) float32 S; the right camera's pose is
            ``pose @ S`` (S[0, 3] = baseline in metres).
        frame_ids: ids of the temporal frames t' (e.g. t-1, t+1; possibly one).
        frames: (H, W, 3) uint8 RGB of each temporal frame, in ``frame_ids`` order.
        frame_poses: (4, 4) float32 camera-to-world of each temporal frame.
    """

    frame_id: int
    keyframe: np.ndarray
    pose: np.ndarray
    intrinsics: np.ndarray
    stereo: np.ndarray
    stereo_transform: np.ndarray
    frame_ids: tuple[int, ...]
    frames: tuple[np.ndarray, ...]
    frame_poses: tuple[np.ndarray, ...]

    def __post_init__(self) -> None:
        hw = self.keyframe.shape[:2]
        for name, image in [("keyframe", self.keyframe), ("stereo", self.stereo), *(("frame", f) for f in self.frames)]:
            if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8 or image.shape[:2] != hw:
                raise ValueError(f"{name} image must be (H, W, 3) uint8 of size {hw}, got {image.shape} {image.dtype}")
        if not (len(self.frame_ids) == len(self.frames) == len(self.frame_poses)):
            raise ValueError(
                f"{len(self.frame_ids)} frame ids, {len(self.frames)} frames and {len(self.frame_poses)} poses"
            )

    @property
    def hw(self) -> tuple[int, int]:
        """(H, W) target size."""
        return tuple(self.keyframe.shape[:2])

    @property
    def baseline(self) -> float:
        """Stereo baseline in metres."""
        return float(self.stereo_transform[0, 3])

    @property
    def stereo_pose(self) -> np.ndarray:
        """(4, 4) float32 camera-to-world of the right camera."""
        return (self.pose @ self.stereo_transform).astype(np.float32)

    @property
    def fx(self) -> float:
        """Focal length in pixels of the target size."""
        return float(self.intrinsics[0, 0])


def network_image(image: np.ndarray, device: Device = "cpu") -> torch.Tensor:
    """(H, W, 3) uint8 -> (1, 3, H, W) float32 in [-0.5, 0.5] (cost volume and network input)."""
    return unit_image(image, device).sub_(NETWORK_SHIFT)


def unit_image(image: np.ndarray, device: Device = "cpu") -> torch.Tensor:
    """(H, W, 3) uint8 -> (1, 3, H, W) float32 in [0, 1] (perceptual errors)."""
    import torch  # here: the classical depth stage reads KeyframeViews without torch (seconds to import)

    # A copy: reader arrays may be read-only views, which torch refuses to wrap.
    t = torch.from_numpy(np.array(image, dtype=np.uint8, copy=True)).to(device)
    return t.permute(2, 0, 1).unsqueeze(0).float().div_(UINT8_MAX)


def matrix(m: np.ndarray, device: Device = "cpu") -> torch.Tensor:
    """(4, 4) numpy -> (1, 4, 4) float32 tensor."""
    import torch

    return torch.as_tensor(np.asarray(m, np.float32), device=device).unsqueeze(0)
