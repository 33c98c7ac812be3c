"""What every placement step of the scene layout shares: the camera track, the collision test and the context.

:class:`LayoutContext` carries the scene's random generator, parameters,
street, camera track, the :class:`Placer` that keeps the objects placed so
far, and the camera's horizontal half field of view; the placement helpers
(:mod:`datagen.synth.traffic`, :mod:`datagen.synth.parked`,
:mod:`datagen.synth.pedestrians`) take it as their first argument.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from datagen.synth import objects as ob
from datagen.synth.params import SceneParams
from datagen.synth.street import Street

#: Camera car footprint around the camera (metres): half width, and how far
#: it reaches ahead of / behind the camera (KITTI's camera sits on the roof).
_EGO_HALF_WIDTH_M = 0.95
_EGO_AHEAD_M = 1.5
_EGO_BEHIND_M = 3.0
#: Attempts for a filler object before dropping it.
FILLER_TRIES = 8


@dataclasses.dataclass(frozen=True)
class CameraTrack:
    """The camera positions the layout needs (street frame).

    Attributes:
        x, z: (F,) camera centre positions.
        yaw: (F,) heading angles.
        mean_speed: Mean forward speed, m/frame.
    """

    x: np.ndarray
    z: np.ndarray
    yaw: np.ndarray
    mean_speed: float

    @classmethod
    def from_poses(cls, poses: np.ndarray) -> "CameraTrack":
        """Build from (F, 4, 4) camera-to-street poses."""
        z = poses[:, 2, 3]
        speed = float((z[-1] - z[0]) / max(len(z) - 1, 1))
        yaw = np.arctan2(poses[:, 0, 2], poses[:, 2, 2])
        return cls(poses[:, 0, 3].copy(), z.copy(), yaw, speed)

    def z_at(self, frame: float) -> float:
        """Camera z at a (possibly fractional or later) frame."""
        last = len(self.z) - 1
        if frame <= last:
            return float(np.interp(frame, np.arange(last + 1), self.z))
        return float(self.z[-1] + (frame - last) * self.mean_speed)


class Placer:
    """Keeps placed objects and tests new ones for collisions.

    The camera's own car is the first footprint track; every object added
    after it must not overlap any earlier track at any frame, nor be refused
    by a veto (:meth:`add_veto`; none unless the small movers add them).

    Args:
        camera: The camera positions.
        frames: Number of frames of the scene.
        margin: Extra clearance between footprints (metres).
    """

    def __init__(self, camera: CameraTrack, frames: int, margin: float):
        self.frames = frames
        self.margin = margin
        centre = np.stack([camera.x, camera.z - (_EGO_BEHIND_M - _EGO_AHEAD_M) / 2.0], axis=-1)
        half = np.array([_EGO_HALF_WIDTH_M, (_EGO_AHEAD_M + _EGO_BEHIND_M) / 2.0])
        self.tracks = [ob.Footprints(centre, np.eye(2), half + margin / 2.0)]
        self.objects: list[ob.Movable] = []
        self.vetoes: list[tuple[int, Callable[[ob.Movable], bool]]] = []

    def fits(self, obj: ob.Movable) -> bool:
        """Whether ``obj`` overlaps no placed object (nor the camera car) at any frame and no veto refuses it."""
        new = ob.footprints(obj, self.frames, self.margin)
        if any(ob.overlap_frames(new, t).any() for t in self.tracks):
            return False
        return not any(refuses(obj) for _, refuses in self.vetoes)

    def add_veto(self, refuses: Callable[[ob.Movable], bool]) -> None:
        """Refuse every later object for which ``refuses(obj)`` is true (undone with the objects placed before it)."""
        self.vetoes.append((len(self.objects), refuses))

    def add(self, obj: ob.Movable) -> None:
        """Place ``obj`` (without testing it)."""
        self.tracks.append(ob.footprints(obj, self.frames, self.margin))
        self.objects.append(obj)

    def mark(self) -> int:
        """A mark to :meth:`undo` back to: the number of objects placed."""
        return len(self.objects)

    def undo(self, mark: int) -> None:
        """Remove the objects placed since :meth:`mark` returned ``mark``."""
        del self.objects[mark:]
        del self.tracks[mark + 1 :]
        self.vetoes = [(at, refuses) for at, refuses in self.vetoes if at <= mark]


@dataclasses.dataclass(frozen=True)
class LayoutContext:
    """What the placement helpers of one scene share.

    Attributes:
        rng: The scene's object random generator; every draw goes through it,
            in placement order (the same seed gives the same objects).
        params: Scene parameters.
        street: The static street.
        camera: The camera positions.
        placer: The objects placed so far and the collision test.
        half_fov: Horizontal half field of view of the camera (radians).
    """

    rng: np.random.Generator
    params: SceneParams
    street: Street
    camera: CameraTrack
    placer: Placer
    half_fov: float

    @property
    def frames(self) -> int:
        """Number of frames of the scene."""
        return self.placer.frames


def length(obj: ob.Movable) -> float:
    """Footprint length of ``obj`` along its heading (metres)."""
    return 2.0 * obj.half_footprint()[1]


def with_centre_z(obj: ob.Movable, z: float) -> ob.Movable:
    """``obj`` with its footprint centre moved to street z (metres) at frame 0."""
    return dataclasses.replace(obj, z0=z)
