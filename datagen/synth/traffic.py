"""Moving cars: crossing traffic, the car ahead in the camera's lane, oncoming cars and a kerb crawler.

Each ``*_car`` function draws one car for a hard case (its position and
speed chosen so that the case shows within the first ``HARD_CASE_FRAMES``
frames, docs/synthetic.md); the ``fill_*`` functions and
:func:`kerb_crawler` add the ordinary traffic of the second pass, keeping
only cars that fit (:meth:`~datagen.synth.placement.Placer.fits`).
"""

from __future__ import annotations

import math

import numpy as np

from datagen.synth import objects as ob
from datagen.synth.appearance import draw_car
from datagen.synth.params import (
    HARD_CASE_FRAMES,
    HARD_LINE_OF_SIGHT,
    HARD_NEAR_MOVING,
    HARD_PLAIN_MOVING,
    HARD_SLOW_ONCOMING,
    MOTION_CROSSING,
    MOTION_LINE_OF_SIGHT,
    MOTION_ONCOMING,
    MOTION_SAME,
)
from datagen.synth.placement import FILLER_TRIES, LayoutContext, length, with_centre_z

#: Lateral jitter of lane positions (metres).
_LANE_JITTER_M = 0.15
#: When the first crossing car passes the camera's lane (frame ranges).
_CROSS_EARLY_PROBABILITY = 0.7
_CROSS_EARLY_FRAMES = (-5.0, -1.5)
_CROSS_LATE_FRAMES = (HARD_CASE_FRAMES - 2.0, HARD_CASE_FRAMES + 1.0)


def crossing_car(ctx: LayoutContext, plain: bool, *, index: int = 0, roles: tuple[str, ...]) -> ob.Movable:
    """A car crossing the street through the ``index``-th intersection.

    It moves left or right at constant speed; its centre passes the camera's
    lane at frame ``t_cross``: shortly before or after the hard-case window
    for the first intersection (so it is on the road during the window), and
    when the camera is about 30 m away for the others (x0 is infinite when
    the camera never gets that close).

    Args:
        ctx: The layout context.
        plain: Uniformly coloured, untextured body.
        index: Which intersection of ``ctx.street.intersections``.
        roles: Hard cases it is placed for.
    """
    rng, camera = ctx.rng, ctx.camera
    start, end = ctx.street.intersections[index]
    centre = (start + end) / 2.0
    direction = 1.0 if rng.random() < 0.5 else -1.0
    # Keep right: a car heading +x drives on the -z half of the side street.
    lane_z = centre - direction * (end - start) / 4.0
    speed = rng.uniform(*ctx.params.crossing_speed)
    if index == 0:
        # It passes in front of the camera's lane just before or just after
        # the window, so it crosses the road in view without hiding the far
        # car ahead in that lane for most of the window.
        early = rng.random() < _CROSS_EARLY_PROBABILITY
        t_cross = rng.uniform(*(_CROSS_EARLY_FRAMES if early else _CROSS_LATE_FRAMES))
    else:
        t_cross = float(np.interp(centre - 30.0, camera.z, np.arange(len(camera.z)), right=np.inf))
    x0 = camera.x[0] - direction * speed * t_cross
    yaw = direction * math.pi / 2.0
    return draw_car(
        ctx,
        x=x0,
        z=lane_z,
        vx=direction * speed,
        vz=0.0,
        yaw=yaw,
        motion=MOTION_CROSSING,
        plain=plain,
        roles=roles,
    )


def line_of_sight_car(ctx: LayoutContext) -> ob.Movable:
    """A far car ahead in the camera's lane, at about the camera's speed."""
    rng, camera = ctx.rng, ctx.camera
    car = draw_car(
        ctx,
        x=rng.uniform(-_LANE_JITTER_M, _LANE_JITTER_M),
        z=0.0,
        vx=0.0,
        vz=camera.mean_speed + rng.uniform(*ctx.params.line_of_sight_speed_delta),
        yaw=0.0,
        motion=MOTION_LINE_OF_SIGHT,
        plain=False,
        roles=(HARD_LINE_OF_SIGHT,),
    )
    rear = camera.z[0] + rng.uniform(*ctx.params.line_of_sight_gap_m)
    return with_centre_z(car, rear + length(car) / 2.0)


def _oncoming_car(ctx: LayoutContext, speed: float, plain: bool, roles: tuple, van_ok: bool = True) -> ob.Movable:
    """A car in the oncoming lane (jittered across it) driving towards the camera at ``speed`` m/frame."""
    return draw_car(
        ctx,
        x=ctx.street.oncoming_x + ctx.rng.uniform(-_LANE_JITTER_M, _LANE_JITTER_M),
        z=0.0,
        vx=0.0,
        vz=-speed,
        yaw=math.pi,
        motion=MOTION_ONCOMING,
        plain=plain,
        van_ok=van_ok,
        roles=roles,
    )


def near_oncoming_car(ctx: LayoutContext, plain: bool) -> ob.Movable:
    """An oncoming car whose front passes the camera within the window (never a van)."""
    rng, params = ctx.rng, ctx.params
    speed = rng.uniform(*params.near_oncoming_speed)
    t_pass = rng.uniform(*params.near_oncoming_pass_frame)
    roles = (HARD_NEAR_MOVING,) + ((HARD_PLAIN_MOVING,) if plain else ())
    car = _oncoming_car(ctx, speed, plain, roles, van_ok=False)
    front = ctx.camera.z_at(t_pass) + speed * t_pass
    return with_centre_z(car, front + length(car) / 2.0)


def slow_oncoming_car(ctx: LayoutContext, plain: bool) -> ob.Movable:
    """A slow oncoming car (0.5-0.8 m/frame) visible over the window."""
    rng, params = ctx.rng, ctx.params
    speed = rng.uniform(*params.slow_oncoming_speed)
    roles = (HARD_SLOW_ONCOMING,) + ((HARD_PLAIN_MOVING,) if plain else ())
    car = _oncoming_car(ctx, speed, plain, roles)
    front = ctx.camera.z[0] + rng.uniform(*params.slow_oncoming_start_m)
    return with_centre_z(car, front + length(car) / 2.0)


def kerb_crawler(ctx: LayoutContext) -> None:
    """Place a car creeping ahead along the right parking lane, in the camera's
    direction (looking for a space); the camera slowly overtakes it.
    """
    rng, params = ctx.rng, ctx.params
    for _ in range(FILLER_TRIES):
        car = draw_car(
            ctx,
            x=ctx.street.parked_x_right,
            z=0.0,
            vx=0.0,
            vz=rng.uniform(*params.crawler_speed),
            yaw=0.0,
            motion=MOTION_SAME,
            plain=rng.random() < params.plain_probability,
        )
        rear = ctx.camera.z[0] + rng.uniform(*params.crawler_start_m)
        car = with_centre_z(car, rear + length(car) / 2.0)
        if ctx.placer.fits(car):  # it may drive through an intersection
            ctx.placer.add(car)
            return


def fill_oncoming(ctx: LayoutContext, z_from: float, z_to: float) -> None:
    """Place oncoming cars from street z ``z_from`` to ``z_to`` (metres), ``params.oncoming_spacing_m`` apart."""
    rng, params = ctx.rng, ctx.params
    z = z_from
    while z < z_to:
        speed = rng.uniform(*params.oncoming_speed)
        car = draw_car(
            ctx,
            x=ctx.street.oncoming_x + rng.uniform(-_LANE_JITTER_M, _LANE_JITTER_M),
            z=z,
            vx=0.0,
            vz=-speed,
            yaw=math.pi,
            motion=MOTION_ONCOMING,
            plain=rng.random() < params.plain_probability,
        )
        if ctx.placer.fits(car):
            ctx.placer.add(car)
        z += rng.uniform(*params.oncoming_spacing_m)


def fill_crossings(ctx: LayoutContext) -> None:
    """Place a crossing car at each intersection after the first (the first holds the hard case)."""
    for index in range(1, len(ctx.street.intersections)):
        for _ in range(FILLER_TRIES):
            car = crossing_car(ctx, ctx.rng.random() < ctx.params.plain_probability, index=index, roles=())
            if not math.isfinite(car.x0):
                break
            if ctx.placer.fits(car):
                ctx.placer.add(car)
                break
