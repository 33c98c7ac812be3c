"""A complete synthetic scene: camera, street, objects, light and textures.

:func:`build_scene` is a pure function of (seed, frames, size, params): it
draws everything from independent random streams of the seed, so the same
arguments always give the same scene.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from datagen.synth.camera import (
    Intrinsics,
    camera_trajectory,
    intrinsics_for,
    stereo_offset,
    world_poses,
)
from datagen.synth.kitti import format_poses, parse_poses
from datagen.synth.layout import build_objects
from datagen.synth.objects import Movable
from datagen.synth.params import DEFAULT_PARAMS, SceneParams
from datagen.synth.placement import CameraTrack
from datagen.synth.street import Street, build_street
from datagen.synth.textures import TextureSet, build_textures

#: Independent random streams of a scene seed.
_STREAM_CAMERA = 1
_STREAM_STREET = 2
_STREAM_OBJECTS = 3
_STREAM_LIGHT = 4
_STREAM_SMALL_MOVERS = 6  # 5 is the per-image noise (synthesize.py)
#: Exposure factors are kept within this many standard deviations.
_EXPOSURE_CLIP_SIGMA = 3.0


@dataclass(frozen=True)
class Scene:
    """Everything needed to render and describe one sequence.

    Attributes:
        seed: The scene seed.
        frames: Number of frames.
        size: Image size (H, W) in pixels.
        intrinsics: Camera intrinsics (both cameras).
        poses: (F, 4, 4) left camera-to-world poses, exactly as written to
            the poses file (world = first left camera).
        street_from_world: 4x4 transform from the world frame to the street
            frame the geometry is defined in.
        street: The static street.
        objects: The movable objects (track ids 1..n).
        sun: Unit vector towards the sun (street frame).
        exposure: (F,) exposure factor of each frame (both cameras).
        textures: The noise textures.
        params: The scene parameters used.
    """

    seed: int
    frames: int
    size: tuple[int, int]
    intrinsics: Intrinsics
    poses: np.ndarray
    street_from_world: np.ndarray
    street: Street
    objects: tuple[Movable, ...]
    sun: np.ndarray
    exposure: np.ndarray
    textures: TextureSet
    params: SceneParams

    def camera_to_street(self, frame: int, right: bool = False) -> np.ndarray:
        """4x4 pose of the left (or right) camera in the street frame."""
        pose = self.street_from_world @ self.poses[frame]
        return pose @ stereo_offset() if right else pose

    @functools.cached_property
    def object_table(self) -> np.ndarray:
        """(n, 5) rows ``x0, z0, vx, vz, footprint radius`` of the objects."""
        return np.array(
            [(o.x0, o.z0, o.vx, o.vz, float(np.hypot(*o.half_footprint()))) for o in self.objects], dtype=np.float64
        ).reshape(-1, 5)

    def object_by_id(self, track_id: int) -> Movable:
        """The object with a given track id."""
        return self.objects[track_id - 1]


def build_scene(seed: int, frames: int, size: tuple[int, int], params: SceneParams = DEFAULT_PARAMS) -> Scene:
    """Draw a scene.

    Args:
        seed: Non-negative scene seed.
        frames: Number of frames (>= 1).
        size: Image size (H, W) in pixels.
        params: Scene parameters.

    Returns:
        The scene.
    """
    intrinsics = intrinsics_for(size)
    street_poses = camera_trajectory(np.random.default_rng([seed, _STREAM_CAMERA]), frames, params)
    # Render from exactly the poses the file will hold.
    poses = parse_poses(format_poses(world_poses(street_poses)))
    street_from_world = street_poses[0]
    camera = CameraTrack.from_poses(street_from_world[None] @ poses)
    street = build_street(np.random.default_rng([seed, _STREAM_STREET]), float(camera.z[-1]), params)
    objects = build_objects(
        np.random.default_rng([seed, _STREAM_OBJECTS]),
        street,
        camera,
        intrinsics,
        frames,
        params,
        movers_rng=np.random.default_rng([seed, _STREAM_SMALL_MOVERS]),
    )
    light = np.random.default_rng([seed, _STREAM_LIGHT])
    elevation = light.uniform(*params.sun_elevation_rad)
    azimuth = light.uniform(-math.pi, math.pi)
    sun = np.array(
        [math.cos(elevation) * math.sin(azimuth), -math.sin(elevation), math.cos(elevation) * math.cos(azimuth)]
    )
    jitter = np.clip(light.standard_normal(frames), -_EXPOSURE_CLIP_SIGMA, _EXPOSURE_CLIP_SIGMA)
    exposure = 1.0 + params.exposure_jitter * jitter
    return Scene(
        seed=seed,
        frames=frames,
        size=tuple(size),
        intrinsics=intrinsics,
        poses=poses,
        street_from_world=street_from_world,
        street=street,
        objects=tuple(objects),
        sun=sun,
        exposure=exposure,
        textures=build_textures(seed),
        params=params,
    )
