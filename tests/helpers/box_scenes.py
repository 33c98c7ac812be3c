"""A textured box face before a far textured wall, rendered exactly for far evidence and the static residual."""

from typing import Callable

import numpy as np

from datagen.stages.moving_far import FarViews
from datagen.stages.types import Instances
from datagen.stages.views import KeyframeViews
from helpers.mask_scenes import uint8_image
from helpers.monorec_scenes import Plane, intrinsics, pose, render

H, W = 96, 192
FOCAL = 150.0
BASELINE = 0.5


def render_box_scene(planes: Callable[[int], list[Plane]], box_z: float, frames: int):
    """Views of t, far views of t-``frames`` .. t+``frames``, and the box's instance (the pixels at ``box_z`` in t).

    ``planes(f)`` gives the scene at frame f; the camera drives forward 1 m/frame, its stereo
    partner BASELINE metres to the right.
    """
    k = intrinsics(H, W, FOCAL)
    images, depths = {}, {}
    for f in range(-frames, frames + 1):
        img, d = render(planes(f), k, pose(z=float(f)), H, W)
        images[f], depths[f] = uint8_image(img), d[0].numpy()
    right, _ = render(planes(0), k, pose(x=BASELINE), H, W)
    s = np.eye(4, dtype=np.float32)
    s[0, 3] = BASELINE
    views = KeyframeViews(
        frame_id=0,
        keyframe=images[0],
        pose=pose().numpy(),
        intrinsics=k.numpy(),
        stereo=uint8_image(right),
        stereo_transform=s,
        frame_ids=(-1, 1),
        frames=(images[-1], images[1]),
        frame_poses=(pose(z=-1.0).numpy(), pose(z=1.0).numpy()),
    )
    ids = tuple(f for j in range(2, frames + 1) for f in (-j, j))
    far = FarViews(ids, tuple(images[f] for f in ids), tuple(pose(z=float(f)).numpy() for f in ids))
    box = np.abs(depths[0] - box_z) < 0.01
    instances = Instances(box[None], ("car",), np.ones(1, np.float32), np.array([1001]))
    return views, far, instances
