"""An exact two-surface stereo scene for the depth and moving stage tests.

A textured wall and a textured box face (optionally moving sideways), ray
cast by :mod:`monorec_scenes` for a camera that drives forward with a
sideways drift, plus the right camera of a stereo rig.
"""

from __future__ import annotations

import numpy as np
import torch

from datagen.stages.views import KeyframeViews
from helpers.monorec_scenes import Plane, intrinsics, pose, render

H, W = 96, 192
FOCAL = 150.0
BASELINE = 0.5
BACK_Z, OBJECT_Z = 12.0, 5.0


def uint8_image(image: torch.Tensor) -> np.ndarray:
    """A rendered (3, H, W) image in [-0.5, 0.5] as (H, W, 3) uint8 RGB."""
    return np.clip(np.rint((image.permute(1, 2, 0).numpy() + 0.5) * 255), 0, 255).astype(np.uint8)


def stereo_views(images: dict, poses: dict, k: torch.Tensor) -> KeyframeViews:
    """Keyframe 1 with temporal frames 0 and 2 and the right camera, from views named key, prev, next, stereo.

    Args:
        images: name -> (H, W, 3) uint8 RGB.
        poses: name -> (4, 4) camera-to-world tensor.
        k: (4, 4) intrinsics (pixels).
    """
    s = np.eye(4, dtype=np.float32)
    s[0, 3] = BASELINE
    return KeyframeViews(
        frame_id=1,
        keyframe=images["key"],
        pose=poses["key"].numpy(),
        intrinsics=k.numpy(),
        stereo=images["stereo"],
        stereo_transform=s,
        frame_ids=(0, 2),
        frames=(images["prev"], images["next"]),
        frame_poses=(poses["prev"].numpy(), poses["next"].numpy()),
    )


def scene(object_shift: float = 0.0, every_depth: bool = False):
    """A textured wall at BACK_Z and a textured box face at OBJECT_Z (metres); camera drives forward 1 m/frame
    with a sideways drift (parallax away from the image centre). ``object_shift`` moves the box
    sideways by that many metres per frame (a moving object).

    Returns:
        views: :class:`KeyframeViews` (keyframe id 1, temporal frames 0 and 2).
        depth: (H, W) float32 keyframe depth in metres (inf where nothing is
            hit), or with ``every_depth`` a dict frame id -> depth.
    """
    k = intrinsics(H, W, FOCAL)
    wall = lambda: Plane(BACK_Z, seed=1)
    box = lambda s: Plane(OBJECT_Z, seed=2, x_range=(-2.0, 1.0), y_range=(-1.0, 1.5), shift=(s, 0.0))
    poses = {"prev": pose(x=-0.3, z=-1.0), "key": pose(), "next": pose(x=0.3, z=1.0), "stereo": pose(x=BASELINE)}
    shifts = {"prev": -object_shift, "key": 0.0, "next": object_shift, "stereo": 0.0}
    images, depths = {}, {}
    for name, p in poses.items():
        img, d = render([wall(), box(shifts[name])], k, p, H, W)
        images[name] = uint8_image(img)
        depths[name] = d[0].numpy()
    views = stereo_views(images, poses, k)
    if every_depth:
        # Depth of each view by frame id (1 the keyframe, 0 and 2 the temporal frames).
        return views, {1: depths["key"], 0: depths["prev"], 2: depths["next"]}
    return views, depths["key"]
