"""The occlusion test of the moving stage (``moving.occlusion: static_depth``)."""

import numpy as np
from helpers.mask_scenes import OBJECT_Z, H, W, scene

from datagen.stages.moving_occlusion import occluded_in_frames
from datagen.stages.types import DepthMaps


def _known(depth):
    ok = np.isfinite(depth)
    d = np.where(ok, depth, 0).astype(np.float32)
    return DepthMaps(d, ok, d, ok)


def test_occlusion_by_a_nearer_surface_in_a_temporal_frame():
    import torch

    views, depths = scene(every_depth=True)
    key = _known(depths[1])
    static = torch.from_numpy(key.static)[None, None]
    # With the neighbours' true depth, only keyframe points that the box hides in t' are flagged:
    # a thin strip of wall beside the box.
    occluded = occluded_in_frames(views, static, [_known(depths[0]), _known(depths[2])], tolerance=0.1)
    assert occluded.shape == (2, H, W)
    box = np.abs(depths[1] - OBJECT_Z) < 0.01
    assert not occluded[:, torch.from_numpy(box)].any()  # the box is in front of everything
    assert 0 < occluded.float().mean() < 0.1
    # A neighbour that sees a surface at 2 m everywhere hides every keyframe point; an unknown one nothing.
    wall = np.full_like(key.static, 2.0)
    near = DepthMaps(wall, np.ones_like(key.static_valid), wall, np.ones_like(key.static_valid))
    occluded = occluded_in_frames(views, static, [near, None], tolerance=0.1)
    assert occluded[0][torch.from_numpy(key.static_valid)].float().mean() > 0.9
    assert not occluded[1].any()
