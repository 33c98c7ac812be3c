"""The small-mover cases (issue 26): far oncoming cars, crossing pedestrians, parked objects beside them.

Placed only when the scene parameters ask for them
(``SceneParams.far_oncoming_cars``, ``crossing_pedestrians``,
``parked_beside_movers``; the ``small-movers`` scenario), right after the
hard cases of :mod:`datagen.synth.layout` and before the filler traffic, from
their own random stream (the hard cases of a seed stay as they are). Unlike
the hard cases they last the whole sequence, whatever its length, and they
are sized in the image:

* a **far oncoming car** drives towards the camera in the oncoming lane for
  the whole sequence; it is nearest (and largest) at the last frame, where its boxes cover
  ``far_oncoming_peak_pixels`` pixels at 256 x 512 (800-1,500: 22-30 m away);
* a **crossing pedestrian** walks across the carriageway ahead (kerb to
  kerb, on the road at every frame) at ``crossing_pedestrian_speed``
  (1-1.5 m/s), nearest at the last frame with ``crossing_pedestrian_peak_pixels``
  pixels (300-600: 15-21 m away);
* **beside** each far oncoming car a parked car at the left kerb, level with
  it (within 3 m) at some frame (side by side in the image then; or at the
  nearest free kerb spot from there), and beside each crossing pedestrian
  a standing one where it came from, 1.2-2.5 m behind its first position
  (side by side in the image at the start; never in its path: a walker
  passing through a standing pedestrian, their masks swapping places, is
  another failure mode than the issue's).

Sizes are those of :func:`~datagen.synth.apparent_size.projected_pixels`
(occlusion ignored). So that their pixels are really seen, a mover is placed
only where the objects placed before it (and its neighbour) hide more than
``_MAX_HIDDEN_SHARE`` (half) of its pixels
(:class:`~datagen.synth.apparent_size.ImageTrack`) in at most half of the
frames, and less than ``1 - _LAST_FRAME_SEEN`` (15%) at the last frame,
where it is sized (the slow oncoming car or the crossing car of the hard
cases may hide it for a while); every object placed after it must keep that
so (a veto of the :class:`~datagen.synth.placement.Placer`). Where that
cannot be met (short sequences, whose view the hard cases fill), the set is
placed without it.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from datagen.synth import objects as ob
from datagen.synth.apparent_size import ImageTrack, distance_for_pixels, projected_pixels
from datagen.synth.appearance import draw_car, draw_pedestrian
from datagen.synth.params import (
    HARD_CROSSING_PEDESTRIAN,
    HARD_FAR_ONCOMING,
    HARD_PARKED_BESIDE_MOVER,
    MOTION_CROSSING,
    MOTION_ONCOMING,
    MOTION_PARKED,
)
from datagen.synth.parked import parked_car
from datagen.synth.placement import LayoutContext, length, with_centre_z

#: Attempts per object, per mover with its neighbour, and for the whole set, before giving up.
_TRIES_PER_OBJECT = 40
_TRIES_PER_PAIR = 5
_TRIES_PER_SET = 10
#: Distances (metres, at the last frame) searched for the wanted size.
_CAR_DISTANCE_M = (8.0, 250.0)
_PEDESTRIAN_DISTANCE_M = (4.0, 150.0)
#: Lateral jitter in the oncoming lane (metres).
_LANE_JITTER_M = 0.15
#: A crossing pedestrian keeps this far from the kerbs (metres).
_KERB_MARGIN_M = 0.4
#: The parked car beside a far oncoming car: offset along the street from it (metres).
_BESIDE_CAR_OFFSET_M = 3.0
#: How far along the kerb (metres, either way) a free spot is searched from there.
_BESIDE_CAR_SEARCH_M = 12
#: The standing pedestrian beside a crossing one: distance across the street
#: behind its first position, and jitter along the street (metres).
_BESIDE_PEDESTRIAN_GAP_M = (1.2, 2.5)
_BESIDE_PEDESTRIAN_JITTER_M = 0.5
#: Share of a mover's pixels hidden above which it counts as hidden at a frame,
#: and the share it must show at the last frame (where it is sized).
_MAX_HIDDEN_SHARE = 0.5
_LAST_FRAME_SEEN = 0.85


def wanted(ctx: LayoutContext) -> bool:
    """Whether the scene parameters ask for any small mover."""
    p = ctx.params
    return p.far_oncoming_cars > 0 or p.crossing_pedestrians > 0


def far_oncoming_car(ctx: LayoutContext) -> ob.Movable:
    """An oncoming car, nearest at the last frame, with a drawn peak size in the image."""
    rng, params, camera = ctx.rng, ctx.params, ctx.camera
    speed = rng.uniform(*params.far_oncoming_speed)
    target = rng.uniform(*params.far_oncoming_peak_pixels)
    car = draw_car(
        ctx,
        x=ctx.street.oncoming_x + rng.uniform(-_LANE_JITTER_M, _LANE_JITTER_M),
        z=0.0,
        vx=0.0,
        vz=-speed,
        yaw=math.pi,
        motion=MOTION_ONCOMING,
        plain=rng.random() < params.plain_probability,
        roles=(HARD_FAR_ONCOMING,),
    )
    last = ctx.frames - 1

    def place(ahead: float) -> ob.Movable:  # its centre ``ahead`` metres ahead of the camera at the last frame
        return with_centre_z(car, float(camera.z[last]) + ahead + speed * last)

    return distance_for_pixels(place, lambda o: projected_pixels(o, last, camera), target, *_CAR_DISTANCE_M)


def crossing_pedestrian(ctx: LayoutContext) -> ob.Movable:
    """A pedestrian crossing the carriageway ahead at walking speed, with a drawn peak size."""
    rng, params, camera, street = ctx.rng, ctx.params, ctx.camera, ctx.street
    speed = rng.uniform(*params.crossing_pedestrian_speed)
    direction = 1.0 if rng.random() < 0.5 else -1.0
    travel = speed * (ctx.frames - 1)
    lo, hi = street.kerb_left + _KERB_MARGIN_M, street.kerb_right - _KERB_MARGIN_M
    start = rng.uniform(lo, hi - travel) if direction > 0 else rng.uniform(lo + travel, hi)
    target = rng.uniform(*params.crossing_pedestrian_peak_pixels)
    ped = draw_pedestrian(
        ctx,
        x=start,
        z=0.0,
        vx=direction * speed,
        vz=0.0,
        yaw=direction * math.pi / 2.0,
        motion=MOTION_CROSSING,
        roles=(HARD_CROSSING_PEDESTRIAN,),
    )
    last = ctx.frames - 1

    def place(ahead: float) -> ob.Movable:
        return with_centre_z(ped, float(camera.z[last]) + ahead)

    return distance_for_pixels(place, lambda o: projected_pixels(o, last, camera), target, *_PEDESTRIAN_DISTANCE_M)


def parked_beside_car(ctx: LayoutContext, mover: ob.Movable) -> Optional[ob.Movable]:
    """A parked car at the left kerb, level with ``mover`` at some frame, or at the nearest free kerb spot from there.

    Spots are tried 1 m apart outwards (out of side streets), up to
    ``_BESIDE_CAR_SEARCH_M``; None when none is free.
    """
    rng = ctx.rng
    frame = rng.uniform(0.0, ctx.frames - 1)
    level = mover.z0 + mover.vz * frame + rng.uniform(-_BESIDE_CAR_OFFSET_M, _BESIDE_CAR_OFFSET_M)
    car = parked_car(
        ctx, right=False, z=0.0, plain=rng.random() < ctx.params.plain_probability, roles=(HARD_PARKED_BESIDE_MOVER,)
    )
    margin = length(car) / 2.0 + 1.0
    for step in range(2 * _BESIDE_CAR_SEARCH_M + 1):
        z = float(level + (step + 1) // 2 * (1 if step % 2 else -1))
        candidate = with_centre_z(car, z)
        if not ctx.street.in_intersection(z, margin=margin) and ctx.placer.fits(candidate):
            return candidate
    return None


def standing_beside_pedestrian(ctx: LayoutContext, walker: ob.Movable) -> ob.Movable:
    """A standing pedestrian where ``walker`` came from: 1.2-2.5 m behind its first position, across the street.

    Side by side with it in the image at the start, never in its path (the
    walker walks away from it).
    """
    rng = ctx.rng
    direction = 1.0 if walker.vx > 0 else -1.0
    return draw_pedestrian(
        ctx,
        x=walker.x0 - direction * rng.uniform(*_BESIDE_PEDESTRIAN_GAP_M),
        z=walker.z0 + rng.uniform(-_BESIDE_PEDESTRIAN_JITTER_M, _BESIDE_PEDESTRIAN_JITTER_M),
        vx=0.0,
        vz=0.0,
        yaw=rng.uniform(-math.pi, math.pi),
        motion=MOTION_PARKED,
        roles=(HARD_PARKED_BESIDE_MOVER,),
    )


def _seen(ctx: LayoutContext, track: ImageTrack, objects: list[ob.Movable]) -> bool:
    """Whether ``objects`` leave the mover of ``track`` seen enough (module docstring)."""
    share = track.visible(objects) / np.maximum(track.projected, 1)
    hidden = (track.projected > 0) & (share < 1.0 - _MAX_HIDDEN_SHARE)
    return 2 * int(hidden.sum()) <= ctx.frames and share[-1] >= _LAST_FRAME_SEEN


def _keep_in_view(ctx: LayoutContext, track: ImageTrack) -> None:
    """Veto every later object that would leave the mover of ``track`` not seen enough."""
    placer = ctx.placer
    placer.add_veto(lambda new: track.may_hide(new) and not _seen(ctx, track, [*placer.objects, new]))


def _place_one(
    ctx: LayoutContext,
    make: Callable[[], Optional[ob.Movable]],
    keep_seen: Optional[Callable[[ob.Movable], ImageTrack]],
) -> Optional[ob.Movable]:
    """Draw with ``make`` until an object fits, place it; None after the tries.

    ``keep_seen(obj)``: the image track of the small mover that must stay
    seen enough (module docstring) once ``obj`` is placed (``obj`` itself, or
    the mover it stands beside); None: no visibility test.
    """
    for _ in range(_TRIES_PER_OBJECT):
        obj = make()
        if obj is None or not ctx.placer.fits(obj):
            continue
        if keep_seen is not None and not _seen(ctx, keep_seen(obj), [*ctx.placer.objects, obj]):
            continue
        ctx.placer.add(obj)
        return obj
    return None


def _place_pair(
    ctx: LayoutContext,
    make_mover: Callable[[LayoutContext], ob.Movable],
    make_neighbour: Callable[[LayoutContext, ob.Movable], Optional[ob.Movable]],
    visible: bool,
) -> bool:
    """Place one small mover and (``parked_beside_movers``) its neighbour; redraw both if the neighbour does not fit."""
    for _ in range(_TRIES_PER_PAIR):
        mark = ctx.placer.mark()
        mover = _place_one(
            ctx, lambda: make_mover(ctx), (lambda obj: ImageTrack(obj, ctx.frames, ctx.camera)) if visible else None
        )
        if mover is None:
            return False
        track = ImageTrack(mover, ctx.frames, ctx.camera)
        beside = (lambda _: track) if visible else None
        if not ctx.params.parked_beside_movers or _place_one(ctx, lambda: make_neighbour(ctx, mover), beside):
            if visible:
                _keep_in_view(ctx, track)
            return True
        ctx.placer.undo(mark)
    return False


def _place_set(ctx: LayoutContext, visible: bool) -> bool:
    """One try at every small mover (and its neighbour); False when one did not fit.

    ``visible``: with the visibility rules of the module docstring.
    """
    params = ctx.params
    cases = [(params.far_oncoming_cars, far_oncoming_car, parked_beside_car)]
    cases.append((params.crossing_pedestrians, crossing_pedestrian, standing_beside_pedestrian))
    return all(
        _place_pair(ctx, make_mover, make_neighbour, visible)
        for count, make_mover, make_neighbour in cases
        for _ in range(count)
    )


def place_small_movers(ctx: LayoutContext) -> None:
    """Place the small movers the parameters ask for (module docstring), redrawing the set until it fits.

    When the visibility rules cannot be met (short sequences, where the hard
    cases fill the view: about one scene in seven at 10 frames, none of 40
    from 16 frames on), the set is placed without them.

    Raises:
        RuntimeError: If they could not be placed at all (not expected for any seed; the tests run several).
    """
    for visible in (True, False):
        for _ in range(_TRIES_PER_SET):
            mark = ctx.placer.mark()
            if _place_set(ctx, visible):
                return
            ctx.placer.undo(mark)
    raise RuntimeError("could not place the small-mover objects of this scene")
