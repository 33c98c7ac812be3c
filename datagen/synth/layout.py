"""Random placement of the movable objects, hard cases first.

Every scene is built in two passes. The first places one object for each
hard case of ``params.HARD_CASES`` so that it shows within the first
``HARD_CASE_FRAMES`` frames (see docs/synthetic.md for the construction of
each), then, when the parameters ask for them, the small movers of
:mod:`datagen.synth.small_movers` (from their own random stream); the
second fills the street with a car creeping along the kerb, parked cars,
oncoming traffic, crossing cars at the further intersections and
pedestrians. Every object is
checked against all earlier ones (and the camera's own car) for overlapping
footprints over all frames of the scene and redrawn (or, for fillers,
dropped) when it collides.

The objects themselves are drawn by :mod:`datagen.synth.traffic` (moving
cars), :mod:`datagen.synth.parked` (parked cars) and
:mod:`datagen.synth.pedestrians`, all sharing one
:class:`~datagen.synth.placement.LayoutContext`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from datagen.synth import objects as ob
from datagen.synth.camera import Intrinsics
from datagen.synth.params import HARD_CROSSING, HARD_PLAIN_MOVING, INSTANCE_CLASS_FACTOR, SceneParams
from datagen.synth.parked import fill_kerb, near_parked_car, occluded_parked_car
from datagen.synth.pedestrians import fill_pedestrians
from datagen.synth.placement import CameraTrack, LayoutContext, Placer
from datagen.synth.small_movers import place_small_movers, wanted
from datagen.synth.street import Street
from datagen.synth.traffic import (
    crossing_car,
    fill_crossings,
    fill_oncoming,
    kerb_crawler,
    line_of_sight_car,
    near_oncoming_car,
    slow_oncoming_car,
)
from datagen.synth.visibility import in_view

#: Attempts to draw a hard-case object before giving up on the whole set.
_TRIES_PER_OBJECT = 60
_TRIES_PER_SET = 40


def _place_hard_cases(ctx: LayoutContext) -> bool:
    """Place one object per hard case; False if the set did not fit."""
    rng, placer = ctx.rng, ctx.placer
    plain_moving = rng.choice(["crossing", "near", "slow"])
    plain_parked = rng.choice(["near", "occluded"])
    steps = [
        lambda: crossing_car(
            ctx,
            plain_moving == "crossing",
            roles=(HARD_CROSSING,) + ((HARD_PLAIN_MOVING,) if plain_moving == "crossing" else ()),
        ),
        lambda: line_of_sight_car(ctx),
        lambda: near_oncoming_car(ctx, plain_moving == "near"),
        lambda: slow_oncoming_car(ctx, plain_moving == "slow"),
        lambda: near_parked_car(ctx, plain_parked == "near"),
    ]
    for make in steps:
        for _ in range(_TRIES_PER_OBJECT):
            obj = make()
            if placer.fits(obj):
                placer.add(obj)
                break
        else:
            return False
    occluded = occluded_parked_car(ctx, plain_parked == "occluded")
    if occluded is None:
        return False
    placer.add(occluded)
    return True


def build_objects(
    rng: np.random.Generator,
    street: Street,
    camera: CameraTrack,
    intrinsics: Intrinsics,
    frames: int,
    params: SceneParams,
    movers_rng: np.random.Generator | None = None,
) -> list[ob.Movable]:
    """Place the movable objects of a scene.

    Args:
        rng: The scene's random generator.
        street: The static street.
        camera: The camera positions.
        intrinsics: Camera intrinsics (for the field of view).
        frames: Number of frames.
        params: Scene parameters.
        movers_rng: The random generator of the small movers (needed when
            ``params`` asks for them; the other objects' draws do not use it).

    Returns:
        The objects that can be seen in at least one frame, with track ids
        1, 2, ... in placement order (hard cases first, then the small movers).

    Raises:
        RuntimeError: If the hard cases or the small movers could not be
            placed (not expected for any seed; the tests run many).
    """
    half_fov = math.atan2(max(intrinsics.cx, intrinsics.width - intrinsics.cx), intrinsics.fx)
    placer = Placer(camera, frames, params.collision_margin_m)
    ctx = LayoutContext(rng=rng, params=params, street=street, camera=camera, placer=placer, half_fov=half_fov)
    for _ in range(_TRIES_PER_SET):
        mark = placer.mark()
        if _place_hard_cases(ctx):
            break
        placer.undo(mark)
    else:
        raise RuntimeError("could not place the hard-case objects of this scene")
    if wanted(ctx):
        if movers_rng is None:
            raise ValueError("the scene parameters ask for small movers but no random generator was given for them")
        place_small_movers(dataclasses.replace(ctx, rng=movers_rng))
    z_from = camera.z[0] - 10.0
    z_to = camera.z[-1] + params.populate_ahead_m
    kerb_crawler(ctx)
    fill_kerb(ctx, True, z_from, z_to)
    fill_kerb(ctx, False, z_from, z_to)
    oncoming_to = z_to + params.oncoming_speed[1] * frames
    fill_oncoming(ctx, camera.z[0] + params.slow_oncoming_start_m[1] + 10.0, oncoming_to)
    fill_crossings(ctx)
    fill_pedestrians(ctx, z_from, z_to)
    visible = [o for o in placer.objects if any(in_view(o, f, camera, half_fov) for f in range(frames))]
    max_id = INSTANCE_CLASS_FACTOR - 1
    return [dataclasses.replace(o, track_id=i + 1) for i, o in enumerate(visible[:max_id])]
