"""Parked cars: along both kerbs, one the camera passes closely and one that passing cars hide.

:func:`near_parked_car` and :func:`occluded_parked_car` are hard cases
(docs/synthetic.md); :func:`fill_kerb` parks the ordinary cars of the second
pass, with gaps and empty stretches, away from the intersections.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from datagen.synth import objects as ob
from datagen.synth.appearance import draw_car
from datagen.synth.params import (
    HARD_CASE_FRAMES,
    HARD_NEAR_PARKED,
    HARD_OCCLUDED_PARKED,
    HARD_PLAIN_PARKED,
    MOTION_PARKED,
)
from datagen.synth.placement import LayoutContext, length, with_centre_z
from datagen.synth.visibility import hidden_share

#: Lateral jitter of kerb positions (metres) and of parked yaw (rad).
_KERB_JITTER_M = 0.1
_PARKED_YAW_JITTER = 0.03
#: Occluded parked car: search range ahead of the camera, step (metres), and
#: the share of its visible extent a passing car must hide at least once.
_OCCLUDED_SEARCH_M = (8.0, 40.0)
_OCCLUDED_FALLBACK_M = (40.0, 70.0)
_OCCLUDED_SEARCH_STEP_M = 1.0
_OCCLUSION_MIN_SHARE = 0.35


def parked_car(ctx: LayoutContext, *, right: bool, z: float, plain: bool, roles: tuple[str, ...] = ()) -> ob.Movable:
    """A parked car at a kerb with its footprint centre at street z.

    Args:
        ctx: The layout context.
        right: At the right kerb (facing the camera's direction), else the
            left one (mostly facing the other way).
        z: Street z of the footprint centre (metres).
        plain: Uniformly coloured, untextured body.
        roles: Hard cases it is placed for.
    """
    street, rng = ctx.street, ctx.rng
    x = street.parked_x_right if right else street.parked_x_left
    yaw = 0.0 if (right or rng.random() < 0.3) else math.pi
    return draw_car(
        ctx,
        x=x + rng.uniform(-_KERB_JITTER_M, _KERB_JITTER_M),
        z=z,
        vx=0.0,
        vz=0.0,
        yaw=yaw + rng.uniform(-_PARKED_YAW_JITTER, _PARKED_YAW_JITTER),
        motion=MOTION_PARKED,
        plain=plain,
        roles=roles,
    )


def near_parked_car(ctx: LayoutContext, plain: bool) -> ob.Movable:
    """A parked car at the right kerb that the camera passes closely."""
    roles = (HARD_NEAR_PARKED,) + ((HARD_PLAIN_PARKED,) if plain else ())
    car = parked_car(ctx, right=True, z=0.0, plain=plain, roles=roles)
    rear = ctx.camera.z[0] + ctx.rng.uniform(*ctx.params.near_parked_start_m)
    return with_centre_z(car, rear + length(car) / 2.0)


def occluded_parked_car(ctx: LayoutContext, plain: bool) -> ob.Movable | None:
    """A parked car at the left kerb placed where passing cars hide it.

    Candidate positions along the kerb are scored by the largest share of
    the car's angular extent that a nearer moving object hides at some frame
    of the window (and must stay well visible at another frame); a random
    one of the nearer half of those hidden by at least
    ``_OCCLUSION_MIN_SHARE`` is taken, searching farther only if none is
    near.

    Returns:
        The car (not yet placed), or None when no kerb position qualifies.
    """
    roles = (HARD_OCCLUDED_PARKED,) + ((HARD_PLAIN_PARKED,) if plain else ())
    template = parked_car(ctx, right=False, z=0.0, plain=plain, roles=roles)
    movers = [o for o in ctx.placer.objects if o.moving]
    window = range(min(ctx.frames, HARD_CASE_FRAMES))
    for search in (_OCCLUDED_SEARCH_M, _OCCLUDED_FALLBACK_M):
        cands = _occlusion_candidates(ctx, template, movers, window, search)
        if cands:
            # Candidates come nearest first; prefer the nearer half.
            return cands[int(ctx.rng.integers(0, max(1, len(cands) // 2)))]
    return None


def _occlusion_candidates(
    ctx: LayoutContext,
    template: ob.Movable,
    movers: Sequence[ob.Movable],
    window: range,
    search: tuple[float, float],
) -> list[ob.Movable]:
    """Kerb positions within ``search`` (metres ahead), nearest first, where
    the car fits, is hidden by at least ``_OCCLUSION_MIN_SHARE`` at some
    window frame and well visible at another.
    """
    camera = ctx.camera
    cands = []
    for ahead in np.arange(*search, _OCCLUDED_SEARCH_STEP_M):
        z = camera.z[0] + ahead
        if ctx.street.in_intersection(z, margin=length(template) / 2.0 + 1.0):
            continue
        cand = with_centre_z(template, z)
        if not ctx.placer.fits(cand):
            continue
        shares = [hidden_share(cand, movers, f, camera, ctx.half_fov) for f in window]
        shares = [s for s in shares if s is not None]
        # Hidden a good part at some frame, but well visible at another.
        if not shares or min(shares) > 1.0 - _OCCLUSION_MIN_SHARE:
            continue
        if max(shares) >= _OCCLUSION_MIN_SHARE:
            cands.append(cand)
    return cands


def fill_kerb(ctx: LayoutContext, right: bool, z_from: float, z_to: float) -> None:
    """Park cars along one kerb from street z ``z_from`` to ``z_to`` (metres).

    Each stretch is occupied with probability ``params.parking_occupancy``
    (else skipped as a driveway); cars keep ``params.parking_gap_m`` apart and
    stay out of the intersections.
    """
    rng, params = ctx.rng, ctx.params
    z = z_from
    while z < z_to:
        if rng.random() > params.parking_occupancy:
            z += rng.uniform(4.0, 12.0)  # an empty stretch (driveway, no parking)
            continue
        car = parked_car(ctx, right=right, z=0.0, plain=rng.random() < params.plain_probability)
        car_length = length(car)
        car = with_centre_z(car, z + car_length / 2.0)
        if not ctx.street.in_intersection(car.z0, margin=car_length / 2.0 + 1.0) and ctx.placer.fits(car):
            ctx.placer.add(car)
            z += car_length + rng.uniform(*params.parking_gap_m)
        else:
            z += 1.0
