"""Movable objects: cars and pedestrians as boxes moving at constant velocity.

An object's frame has its origin on the road at the centre of its footprint,
x to its right, y down, z along its heading (the KITTI camera convention). Its
pose in the street frame at frame f is a yaw about y and the position
``(x0 + vx * f, CAMERA_HEIGHT_M, z0 + vz * f)``. Textures are attached to the
boxes in object coordinates, so they move with the object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from datagen.synth.params import CAMERA_HEIGHT_M, CLASS_CAR, MOTION_PARKED

#: Box parts; materials.py textures each kind differently.
PART_BODY = 0
PART_CABIN = 1
PART_VAN = 2
PART_PEDESTRIAN = 3
PART_HEAD = 4


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in its object's frame (metres).

    Attributes:
        centre: (x, y, z) of the box centre; y is negative above the road.
        half: Half extents along x, y, z.
        part: One of the PART_* kinds.
    """

    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    part: int


@dataclass(frozen=True)
class Movable:
    """A car or pedestrian with a constant-velocity trajectory.

    Attributes:
        track_id: Stable id, unique in the scene (the instance PNG holds
            ``class_id * 1000 + track_id``).
        class_id: 1 car, 2 pedestrian.
        boxes: The object's boxes.
        x0, z0: Street-frame position of the footprint centre at frame 0.
        vx, vz: Velocity in metres per frame (street frame).
        yaw: Heading angle: the object's z axis is ``(sin yaw, 0, cos yaw)``.
        motion: Motion kind (params.MOTION_*).
        colour: Main colour (RGB 0..1): car paint or shirt.
        colour2: Second colour (RGB 0..1): trousers of a pedestrian.
        plain: True for a uniformly coloured, untextured body.
        key: Integer used to vary the texture between objects.
        roles: Hard cases this object was placed for.
    """

    track_id: int
    class_id: int
    boxes: tuple[Box, ...]
    x0: float
    z0: float
    vx: float
    vz: float
    yaw: float
    motion: str
    colour: tuple[float, float, float]
    colour2: tuple[float, float, float]
    plain: bool
    key: int
    roles: tuple[str, ...] = field(default=())

    @property
    def moving(self) -> bool:
        """Whether the object moves at all during the scene."""
        return self.motion != MOTION_PARKED

    @property
    def speed(self) -> float:
        """Speed in metres per frame."""
        return math.hypot(self.vx, self.vz)

    @property
    def is_car(self) -> bool:
        """Whether the object is a car (else a pedestrian)."""
        return self.class_id == CLASS_CAR

    def half_footprint(self) -> tuple[float, float]:
        """Half width (object x) and half length (object z) of the footprint."""
        hx = max(abs(b.centre[0]) + b.half[0] for b in self.boxes)
        hz = max(abs(b.centre[2]) + b.half[2] for b in self.boxes)
        return hx, hz

    def positions(self, frames: np.ndarray) -> np.ndarray:
        """Footprint centres (x, z) at the given frames, shape (n, 2)."""
        f = np.asarray(frames, dtype=np.float64)
        return np.stack([self.x0 + self.vx * f, self.z0 + self.vz * f], axis=-1)

    def pose(self, frame: int) -> np.ndarray:
        """4x4 object-to-street transform at a frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        pose = np.eye(4)
        pose[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
        pose[:3, 3] = (self.x0 + self.vx * frame, CAMERA_HEIGHT_M, self.z0 + self.vz * frame)
        return pose


def car_boxes(
    length: float, width: float, body_height: float, cabin_height: float, cabin_fraction: float, cabin_shift: float
) -> tuple[Box, ...]:
    """Body box on the road plus a narrower, shorter cabin box on top.

    Args:
        length: Body length in metres.
        width: Body width in metres.
        body_height: Body height above the road in metres.
        cabin_height: Cabin height above the body in metres.
        cabin_fraction: Cabin length as a fraction of the body length.
        cabin_shift: Cabin offset towards the rear, as a fraction of length.
    """
    body = Box((0.0, -body_height / 2.0, 0.0), (width / 2.0, body_height / 2.0, length / 2.0), PART_BODY)
    cabin_len = cabin_fraction * length
    cabin = Box(
        (0.0, -body_height - cabin_height / 2.0, -cabin_shift * length),
        (width / 2.0 - 0.08, cabin_height / 2.0, cabin_len / 2.0),
        PART_CABIN,
    )
    return body, cabin


def van_boxes(length: float, width: float, height: float) -> tuple[Box, ...]:
    """A van: one tall box."""
    return (Box((0.0, -height / 2.0, 0.0), (width / 2.0, height / 2.0, length / 2.0), PART_VAN),)


#: Pedestrian proportions: shoulder width, body depth, head size (metres).
_PED_WIDTH_M = 0.5
_PED_DEPTH_M = 0.3
_HEAD_M = 0.22


def pedestrian_boxes(height: float) -> tuple[Box, ...]:
    """A pedestrian: a thin body cuboid with a head box on top."""
    body_h = height - _HEAD_M
    body = Box((0.0, -body_h / 2.0, 0.0), (_PED_WIDTH_M / 2.0, body_h / 2.0, _PED_DEPTH_M / 2.0), PART_PEDESTRIAN)
    head = Box((0.0, -body_h - _HEAD_M / 2.0, 0.0), (_HEAD_M / 2.0, _HEAD_M / 2.0, _HEAD_M / 2.0), PART_HEAD)
    return body, head


@dataclass(frozen=True)
class Footprints:
    """Oriented rectangles of one object over all frames (street x-z plane).

    Attributes:
        centre: (F, 2) centres.
        axes: (2, 2) unit vectors of the object's x and z axes in (x, z).
        half: (2,) half extents along those axes, including a margin.
    """

    centre: np.ndarray
    axes: np.ndarray
    half: np.ndarray


def footprints(obj: Movable, frames: int, margin: float) -> Footprints:
    """The object's footprint at every frame, grown by ``margin / 2``."""
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    hx, hz = obj.half_footprint()
    axes = np.array([[c, -s], [s, c]])  # object x -> (c, -s), z -> (s, c)
    return Footprints(obj.positions(np.arange(frames)), axes, np.array([hx, hz]) + margin / 2.0)


def overlap_frames(a: Footprints, b: Footprints) -> np.ndarray:
    """Per-frame overlap test of two footprint tracks (separating axes).

    Returns:
        (F,) bool, True where the rectangles intersect.
    """
    delta = b.centre - a.centre
    overlap = np.ones(len(delta), dtype=bool)
    for axis in np.concatenate([a.axes, b.axes]):
        dist = np.abs(delta @ axis)
        reach_a = np.sum(a.half * np.abs(a.axes @ axis))
        reach_b = np.sum(b.half * np.abs(b.axes @ axis))
        overlap &= dist <= reach_a + reach_b
    return overlap
