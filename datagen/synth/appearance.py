"""One car or pedestrian with drawn dimensions and colours, at a given position and velocity.

Cars get body and cabin boxes (or a van's one box) of random size and a paint
colour drawn by how common it is on real streets; pedestrians get a random
height and two different clothing colours.
"""

from __future__ import annotations

import numpy as np

from datagen.synth import objects as ob
from datagen.synth.params import CLASS_CAR, CLASS_PEDESTRIAN
from datagen.synth.placement import LayoutContext

#: Car paint colours (RGB 0..1) and their relative frequencies.
_PAINTS = (
    ((0.85, 0.86, 0.87), 4.0),  # white
    ((0.62, 0.63, 0.65), 4.0),  # silver
    ((0.35, 0.36, 0.38), 3.0),  # grey
    ((0.08, 0.08, 0.09), 3.0),  # black
    ((0.12, 0.20, 0.45), 2.0),  # dark blue
    ((0.62, 0.08, 0.07), 2.0),  # red
    ((0.15, 0.32, 0.20), 1.0),  # dark green
    ((0.70, 0.64, 0.50), 1.0),  # beige
    ((0.40, 0.58, 0.78), 1.0),  # light blue
    ((0.85, 0.70, 0.10), 0.5),  # yellow
)
_PAINT_JITTER = 0.03
_CLOTHES = (
    (0.1, 0.1, 0.12),
    (0.2, 0.25, 0.45),
    (0.55, 0.1, 0.1),
    (0.8, 0.8, 0.78),
    (0.3, 0.45, 0.3),
    (0.5, 0.4, 0.3),
    (0.35, 0.35, 0.38),
    (0.75, 0.55, 0.2),
)
_CABIN_FRACTION = (0.48, 0.6)
_CABIN_SHIFT = (0.02, 0.1)
_VAN_HEIGHT_M = (1.9, 2.3)
_VAN_LENGTH_M = (4.6, 5.4)


def _paint(rng: np.random.Generator) -> tuple[float, float, float]:
    weights = np.array([w for _, w in _PAINTS])
    base = np.array(_PAINTS[rng.choice(len(_PAINTS), p=weights / weights.sum())][0])
    return tuple(np.clip(base + rng.normal(0.0, _PAINT_JITTER, 3), 0.02, 0.95))


def draw_car(
    ctx: LayoutContext,
    *,
    x: float,
    z: float,
    vx: float,
    vz: float,
    yaw: float,
    motion: str,
    plain: bool,
    van_ok: bool = True,
    roles: tuple[str, ...] = (),
) -> ob.Movable:
    """A car (or van) with drawn dimensions and paint.

    Args:
        ctx: The layout context (its generator and parameters are used).
        x: Street-frame x of the footprint centre at frame 0 (metres).
        z: Street-frame z of the footprint centre at frame 0 (metres).
        vx: Velocity across the street (m/frame).
        vz: Velocity along the street (m/frame).
        yaw: Heading (radians, 0 = along +z).
        motion: Motion kind (``params.MOTION_*``).
        plain: Uniformly coloured, untextured body.
        van_ok: Whether it may be a van (``params.van_probability``).
        roles: Hard cases it is placed for.
    """
    rng, params = ctx.rng, ctx.params
    width = rng.uniform(*params.car_width_m)
    if van_ok and rng.random() < params.van_probability:
        boxes = ob.van_boxes(rng.uniform(*_VAN_LENGTH_M), width, rng.uniform(*_VAN_HEIGHT_M))
    else:
        boxes = ob.car_boxes(
            rng.uniform(*params.car_length_m),
            width,
            rng.uniform(*params.car_body_height_m),
            rng.uniform(*params.cabin_height_m),
            rng.uniform(*_CABIN_FRACTION),
            rng.uniform(*_CABIN_SHIFT),
        )
    return ob.Movable(
        track_id=0,
        class_id=CLASS_CAR,
        boxes=boxes,
        x0=x,
        z0=z,
        vx=vx,
        vz=vz,
        yaw=yaw,
        motion=motion,
        colour=_paint(rng),
        colour2=(0.05, 0.05, 0.06),
        plain=plain,
        key=int(rng.integers(0, 2**20)),
        roles=roles,
    )


def draw_pedestrian(
    ctx: LayoutContext,
    *,
    x: float,
    z: float,
    vx: float,
    vz: float,
    yaw: float,
    motion: str,
    roles: tuple[str, ...] = (),
) -> ob.Movable:
    """A pedestrian of drawn height with different shirt and trouser colours.

    Args:
        ctx: The layout context (its generator and parameters are used).
        x: Street-frame x of the footprint centre at frame 0 (metres).
        z: Street-frame z of the footprint centre at frame 0 (metres).
        vx: Velocity across the street (m/frame).
        vz: Velocity along the street (m/frame).
        yaw: Heading (radians, 0 = along +z).
        motion: Motion kind (``params.MOTION_*``).
        roles: Hard cases it is placed for.
    """
    rng = ctx.rng
    shirt, trousers = rng.choice(len(_CLOTHES), size=2, replace=False)
    return ob.Movable(
        track_id=0,
        class_id=CLASS_PEDESTRIAN,
        boxes=ob.pedestrian_boxes(rng.uniform(*ctx.params.pedestrian_height_m)),
        x0=x,
        z0=z,
        vx=vx,
        vz=vz,
        yaw=yaw,
        motion=motion,
        colour=_CLOTHES[shirt],
        colour2=_CLOTHES[trousers],
        plain=False,
        key=int(rng.integers(0, 2**20)),
        roles=roles,
    )
