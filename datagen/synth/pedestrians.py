"""Pedestrians on the sidewalks: some standing, some walking along the street."""

from __future__ import annotations

import math

import numpy as np

from datagen.synth.appearance import draw_pedestrian
from datagen.synth.params import MOTION_ONCOMING, MOTION_PARKED, MOTION_SAME
from datagen.synth.placement import FILLER_TRIES, LayoutContext

#: Distance kept from the kerb and the facade (metres).
_SIDEWALK_MARGIN_M = 0.5


def _sidewalk_point(ctx: LayoutContext, right: bool, z_from: float, z_to: float) -> tuple[float, float]:
    street, rng = ctx.street, ctx.rng
    if right:
        x = rng.uniform(street.kerb_right + _SIDEWALK_MARGIN_M, street.right.x - _SIDEWALK_MARGIN_M)
    else:
        x = rng.uniform(street.left.x + _SIDEWALK_MARGIN_M, street.kerb_left - _SIDEWALK_MARGIN_M)
    return x, rng.uniform(z_from, z_to)


def fill_pedestrians(ctx: LayoutContext, z_from: float, z_to: float) -> None:
    """Place pedestrians on both sidewalks from street z ``z_from`` to ``z_to`` (metres).

    Their numbers are Poisson-distributed, ``params.standing_pedestrians``
    standing and ``params.walkers`` walking per 100 m; none stands, or walks
    at its first or last frame, in an intersection.
    """
    rng, params, street, placer = ctx.rng, ctx.params, ctx.street, ctx.placer
    route = (z_to - z_from) / 100.0
    for _ in range(int(rng.poisson(params.standing_pedestrians * route))):
        for _ in range(FILLER_TRIES):
            x, z = _sidewalk_point(ctx, rng.random() < 0.5, z_from, z_to)
            ped = draw_pedestrian(
                ctx, x=x, z=z, vx=0.0, vz=0.0, yaw=rng.uniform(-math.pi, math.pi), motion=MOTION_PARKED
            )
            if not street.in_intersection(z, margin=1.0) and placer.fits(ped):
                placer.add(ped)
                break
    for _ in range(int(rng.poisson(params.walkers * route))):
        for _ in range(FILLER_TRIES):
            x, z = _sidewalk_point(ctx, rng.random() < 0.5, z_from, z_to)
            direction = 1.0 if rng.random() < 0.5 else -1.0
            speed = rng.uniform(*params.walker_speed)
            ped = draw_pedestrian(
                ctx,
                x=x,
                z=z,
                vx=0.0,
                vz=direction * speed,
                yaw=0.0 if direction > 0 else math.pi,
                motion=MOTION_SAME if direction > 0 else MOTION_ONCOMING,
            )
            frames = np.array([0, placer.frames - 1])
            zs = ped.positions(frames)[:, 1]
            if not street.in_intersection(zs, margin=1.0).any() and placer.fits(ped):
                placer.add(ped)
                break
