"""Albedo of every surface: road, sidewalks, facades, cars, pedestrians, sky.

Each function takes surface coordinates in metres (world-fixed for static
surfaces, object-fixed for movable ones) and the pixel footprint on the
surface, and returns RGB albedo in 0..1 as (n, 3) float32. Nothing here
depends on the view beyond the footprint, so a surface point looks the same
in every frame and in both cameras (up to its prefiltering).
"""

from __future__ import annotations

import numpy as np

from datagen.synth import objects as ob
from datagen.synth.street import STYLE_BRICK, STYLE_PANELS, Facade, Street
from datagen.synth.textures import (
    TextureSet,
    coverage,
    detail,
    hash01,
    line_grid,
    rect_coverage,
)

F32 = np.float32

# --- Road and sidewalk (metres) ---------------------------------------------
_ASPHALT_GREY = 0.29
_ASPHALT_TINT = np.array([1.0, 1.0, 1.04], dtype=F32)
_PAINT_GREY = 0.8
_DASH_LENGTH_M = 3.0
_DASH_PERIOD_M = 9.0
_CENTRE_LINE_HALF_M = 0.06
_PARKING_LINE_HALF_M = 0.05
_KERB_HALF_M = 0.15
_KERB_GREY = 0.6
_KERB_JOINT_M = 1.0
_SLAB_M = 0.6
_JOINT_HALF_M = 0.008
_SIDEWALK_COLOUR = np.array([0.56, 0.54, 0.51], dtype=F32)
# Texel sizes (metres) of the noise layers and their amplitudes.
_PATCH_TEXEL_M, _PATCH_AMP = 0.25, 0.10
_MID_TEXEL_M, _MID_AMP = 0.04, 0.2
_GRAIN_TEXEL_M, _GRAIN_AMP = 0.01, 0.22

# --- Facades (metres) --------------------------------------------------------
_BRICK_LENGTH_M = 0.24
_BRICK_HEIGHT_M = 0.075
_MORTAR_HALF_M = 0.006
_MORTAR_COLOUR = np.array([0.74, 0.72, 0.68], dtype=F32)
_PANEL_SIZE_M = (1.5, 1.0)
_PANEL_JOINT_HALF_M = 0.012
_WINDOW_SILL_M = 0.9
_SHOP_WINDOW_FRACTION = 0.62
_SHOP_SILL_M = 0.5
_FRAME_M = 0.07
_MULLION_HALF_M = 0.03
_GLASS_COLOUR = np.array([0.10, 0.13, 0.17], dtype=F32)
_FRAME_COLOURS = np.array([[0.86, 0.86, 0.83], [0.30, 0.28, 0.26], [0.55, 0.56, 0.58]], dtype=F32)
_ROOF_BAND_M = 0.25
_PLINTH_M = 0.45
_WALL_NOISE_TEXEL_M = 0.03
_WALL_GRAIN_TEXEL_M = 0.008

# --- Cars and pedestrians (metres) -------------------------------------------
_CAR_NOISE_TEXEL_M = 0.02
_PAINT_MOTTLE = 0.10
_PAINT_GRAIN = 0.08
_PAINT_DIRT = 0.035
_CAR_GRAIN_TEXEL_M = 0.006
_WHEEL_RADIUS_M = 0.31
_RIM_RADIUS_M = 0.17
_WHEEL_INSET_M = 0.78
_TYRE_COLOUR = np.array([0.04, 0.04, 0.045], dtype=F32)
_RIM_COLOUR = np.array([0.55, 0.55, 0.57], dtype=F32)
_SKIRT_M = 0.2
_SEAMS = (0.18, -0.3)  # door seams, as fractions of the half length
_SEAM_HALF_M = 0.006
_CAR_GLASS = np.array([0.07, 0.09, 0.12], dtype=F32)
_HEADLIGHT = np.array([0.95, 0.95, 0.90], dtype=F32)
_TAILLIGHT = np.array([0.65, 0.05, 0.04], dtype=F32)
_PLATE = np.array([0.90, 0.90, 0.85], dtype=F32)
_GRILLE = np.array([0.08, 0.08, 0.09], dtype=F32)
_SKIN = np.array([0.80, 0.62, 0.50], dtype=F32)
_HAIR = np.array([0.12, 0.08, 0.05], dtype=F32)
_LEG_FRACTION = 0.47

# --- Sky ----------------------------------------------------------------------
_SKY_HORIZON = np.array([0.80, 0.84, 0.90], dtype=F32)
_SKY_ZENITH = np.array([0.40, 0.56, 0.82], dtype=F32)
_SKY_GRADIENT_ELEVATION = 0.35
_CLOUD_TEXELS_PER_RAD = 300.0
_CLOUD_AMP = 0.12


def _mix(a: np.ndarray, b, weight: np.ndarray) -> np.ndarray:
    """Blend colours: ``a * (1 - weight) + b * weight`` per row."""
    w = weight[:, None].astype(F32)
    return a * (1.0 - w) + np.asarray(b, dtype=F32) * w


def _periodic_distance(coord, period, centre):
    """Signed distance to the nearest ``centre + k * period``."""
    return np.mod(coord - centre + period / 2.0, period) - period / 2.0


def ground_albedo(
    x: np.ndarray, z: np.ndarray, fp_x: np.ndarray, fp_z: np.ndarray, street: Street, tex: TextureSet
) -> np.ndarray:
    """Road (asphalt, lane markings), kerbs and paved sidewalks.

    Args:
        x: (n,) street-frame position across the street (metres).
        z: (n,) street-frame position along the street (metres).
        fp_x: (n,) pixel footprint across the street (metres).
        fp_z: (n,) pixel footprint along the street (metres).
        street: The street layout.
        tex: Noise textures.
    """
    fp = np.sqrt(fp_x * fp_z)
    patch = tex.fractal.sample(z, x, _PATCH_TEXEL_M, fp)
    mid = tex.fractal.sample(x, z, _MID_TEXEL_M, fp)
    grain = tex.grain.sample(x, z, _GRAIN_TEXEL_M, fp)
    junction = street.in_intersection(z)
    road = ((x > street.kerb_left) & (x < street.kerb_right)) | junction
    marked = road & ~junction

    grey = _ASPHALT_GREY * (1.0 + _PATCH_AMP * patch + _MID_AMP * mid + _GRAIN_AMP * grain)
    colour = grey[:, None] * _ASPHALT_TINT
    dash_cov = coverage(_periodic_distance(z, _DASH_PERIOD_M, _DASH_LENGTH_M / 2.0), _DASH_LENGTH_M / 2.0, fp_z)
    dash_mean = _DASH_LENGTH_M / _DASH_PERIOD_M
    dash = dash_mean + detail(fp_z, _DASH_PERIOD_M) * (dash_cov - dash_mean)
    paint = (
        coverage(x - street.centre_line, _CENTRE_LINE_HALF_M, fp_x) * dash
        + coverage(x - street.parking_line_right, _PARKING_LINE_HALF_M, fp_x)
        + coverage(x - street.parking_line_left, _PARKING_LINE_HALF_M, fp_x)
    )
    paint = np.clip(paint, 0.0, 1.0) * marked
    colour = _mix(colour, _PAINT_GREY * (1.0 + 0.1 * grain[:, None]), paint)

    kerb_d = np.minimum(np.abs(x - street.kerb_right), np.abs(x - street.kerb_left))
    kerb = coverage(kerb_d, _KERB_HALF_M, fp_x) * ~junction
    outside = ~road
    slab_u = np.where(x > 0, x - street.kerb_right, street.kerb_left - x)
    joints = np.maximum(line_grid(slab_u, _SLAB_M, _JOINT_HALF_M, fp_x), line_grid(z, _SLAB_M, _JOINT_HALF_M, fp_z))
    slab_var = (hash01(np.floor(slab_u / _SLAB_M), np.floor(z / _SLAB_M)) - 0.5) * 0.14
    slab_var = slab_var * detail(fp, _SLAB_M)
    walk = _SIDEWALK_COLOUR * (1.0 + slab_var + 0.1 * mid + 0.12 * grain)[:, None]
    walk = walk * (1.0 - 0.45 * joints)[:, None]
    colour = np.where(outside[:, None], walk, colour)
    kerb_grey = (
        _KERB_GREY * (1.0 + 0.08 * mid + 0.1 * grain) * (1.0 - 0.5 * line_grid(z, _KERB_JOINT_M, _JOINT_HALF_M, fp_z))
    )
    colour = _mix(colour, kerb_grey[:, None] * np.ones(3, F32), kerb)
    return colour.astype(F32)


def facade_albedo(
    u: np.ndarray, h: np.ndarray, block: np.ndarray, facade: Facade, fp_u: np.ndarray, fp_h: np.ndarray, tex: TextureSet
) -> np.ndarray:
    """Building walls: brick, plaster (the noisy base) or panels, with windows.

    Args:
        u: (n,) coordinate along the wall (metres).
        h: (n,) height above the road (metres).
        block: (n,) index of the building in ``facade``.
        facade: The facade the buildings belong to.
        fp_u: (n,) pixel footprint along u (metres).
        fp_h: (n,) pixel footprint along h (metres).
        tex: Noise textures.
    """
    fp = np.sqrt(fp_u * fp_h)
    key = facade.key[block]
    style = facade.style[block]
    shift = (key % 997).astype(F32) * F32(0.37)
    mid = tex.fractal.sample(u + shift, h, _WALL_NOISE_TEXEL_M, fp)
    grain = tex.grain.sample(u + shift, h, _WALL_GRAIN_TEXEL_M, fp)
    base = facade.colour[block].astype(F32)
    colour = base * (1.0 + 0.09 * mid + 0.07 * grain)[:, None]

    brick = style == STYLE_BRICK
    if brick.any():  # running bond, per-brick tone, mortar joints
        hb, ub, fb = h[brick], u[brick], fp[brick]
        row = np.floor(hb / _BRICK_HEIGHT_M)
        ub = ub + np.mod(row, 2) * (_BRICK_LENGTH_M / 2.0)
        col = np.floor(ub / _BRICK_LENGTH_M)
        mortar = np.maximum(
            line_grid(hb, _BRICK_HEIGHT_M, _MORTAR_HALF_M, fp_h[brick]),
            line_grid(ub, _BRICK_LENGTH_M, _MORTAR_HALF_M, fp_u[brick]),
        )
        tone = (hash01(row, col, key[brick]) - 0.5) * 0.3 * detail(fb, _BRICK_LENGTH_M)
        colour[brick] = _mix(colour[brick] * (1.0 + tone)[:, None], _MORTAR_COLOUR, mortar)
    panel = style == STYLE_PANELS
    if panel.any():  # large tiles with dark joints
        hp, up_ = h[panel], u[panel]
        joint = np.maximum(
            line_grid(up_, _PANEL_SIZE_M[0], _PANEL_JOINT_HALF_M, fp_u[panel]),
            line_grid(hp, _PANEL_SIZE_M[1], _PANEL_JOINT_HALF_M, fp_h[panel]),
        )
        tone = (
            (hash01(np.floor(up_ / _PANEL_SIZE_M[0]), np.floor(hp / _PANEL_SIZE_M[1]), key[panel]) - 0.5)
            * 0.12
            * detail(fp[panel], _PANEL_SIZE_M[1])
        )
        colour[panel] = colour[panel] * ((1.0 + tone) * (1.0 - 0.5 * joint))[:, None]

    # Windows: bays along u, floors along h; shop windows on the ground floor.
    bay_w = facade.bay_width[block]
    floor_h = facade.floor_height[block]
    bay = np.floor(u / bay_w)
    level = np.floor(h / floor_h)
    ground = level == 0
    win_w = facade.window_width[block]
    win_h = np.where(ground, _SHOP_WINDOW_FRACTION * floor_h, facade.window_height[block])
    sill = np.where(ground, _SHOP_SILL_M, _WINDOW_SILL_M)
    du = u - (bay + 0.5) * bay_w
    dv = h - level * floor_h - sill - win_h / 2.0
    below_roof = level * floor_h + sill + win_h + _FRAME_M < facade.height[block] - _ROOF_BAND_M
    glass_cov = rect_coverage(du, dv, win_w / 2.0, win_h / 2.0, fp_u, fp_h) * below_roof
    outer = rect_coverage(du, dv, win_w / 2.0 + _FRAME_M, win_h / 2.0 + _FRAME_M, fp_u, fp_h) * below_roof
    mullion = coverage(du, _MULLION_HALF_M, fp_u) * glass_cov
    frame_cov = np.clip(outer - glass_cov + mullion, 0.0, 1.0)
    glass_cov = glass_cov - mullion
    pane = hash01(bay, level, key)
    glass = _GLASS_COLOUR * (0.7 + 0.6 * pane)[:, None] + (0.12 * np.clip(dv / win_h + 0.5, 0.0, 1.0))[:, None]
    frame_colour = _FRAME_COLOURS[key % len(_FRAME_COLOURS)]
    colour = _mix(colour, frame_colour, frame_cov)
    colour = colour * (1.0 - glass_cov[:, None]) + glass * glass_cov[:, None]

    plinth = coverage(h - _PLINTH_M / 2.0, _PLINTH_M / 2.0, fp_h)
    colour = colour * (1.0 - 0.35 * plinth)[:, None]
    roof = coverage(h - (facade.height[block] - _ROOF_BAND_M / 2.0), _ROOF_BAND_M / 2.0, fp_h)
    colour = colour * (1.0 + 0.2 * roof)[:, None]
    return np.clip(colour, 0.0, 1.0).astype(F32)


# --- Movable objects ----------------------------------------------------------


def _face_uv(local: np.ndarray, face: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two in-plane coordinates of box-face points (object frame, metres)."""
    axis = face // 2
    u = np.where(axis == 0, local[:, 2], local[:, 0])
    v = np.where(axis == 1, local[:, 2], local[:, 1])
    return u, v


def _wheels(lz: np.ndarray, hgt: np.ndarray, half_len: float, fp: np.ndarray):
    """Coverage of tyres and rims on a car side (object z, height above road)."""
    tyre = np.zeros_like(lz)
    rim = np.zeros_like(lz)
    for wz in (half_len - _WHEEL_INSET_M, -half_len + _WHEEL_INSET_M):
        d = np.hypot(lz - wz, hgt - _WHEEL_RADIUS_M)
        tyre = np.maximum(tyre, coverage(d, _WHEEL_RADIUS_M, fp))
        rim = np.maximum(rim, coverage(d, _RIM_RADIUS_M, fp))
    return tyre, rim


def _glass(hgt: np.ndarray, bottom: float, top: float) -> np.ndarray:
    """Car glass with a sky reflection brightening towards the top."""
    rel = np.clip((hgt - bottom) / max(top - bottom, 1e-3), 0.0, 1.0)
    return _CAR_GLASS * (1.0 + 1.5 * rel)[:, None]


def car_albedo(
    obj: ob.Movable, box: ob.Box, local: np.ndarray, face: np.ndarray, fp: np.ndarray, tex: TextureSet
) -> np.ndarray:
    """Albedo of a car or van box.

    Plain cars are uniform: paint on body and roof, one glass colour on the
    cabin. Textured cars get paint noise, wheels, lights, a plate, seams and
    framed windows.

    Args:
        obj: The car.
        box: Which of its boxes was hit.
        local: (n, 3) hit points in the object frame (metres).
        face: (n,) face index (2 * axis + (0 for +, 1 for -)).
        fp: (n,) pixel footprint on the face (metres).
        tex: Noise textures.
    """
    n = len(face)
    paint = np.asarray(obj.colour, dtype=F32)
    hgt = -local[:, 1]
    lx, lz = local[:, 0], local[:, 2]
    body_top = -(box.centre[1] - box.half[1])
    bottom = -(box.centre[1] + box.half[1])
    side = face // 2 == 0
    top_face = face == 3
    front = face == 4
    back = face == 5
    if obj.plain:
        if box.part == ob.PART_CABIN:
            return np.where(top_face[:, None], paint, _CAR_GLASS * 1.6).astype(F32)
        return np.broadcast_to(paint, (n, 3)).astype(F32)

    u, v = _face_uv(local, face)
    shift = F32(obj.key % 991) * F32(0.53)
    mottle = tex.fractal.sample(u + shift, v, _CAR_NOISE_TEXEL_M, fp)
    grain = tex.grain.sample(u + shift, v, _CAR_GRAIN_TEXEL_M, fp)
    # Relative variation plus an absolute part, so dark paint is textured too.
    colour = paint * (1.0 + _PAINT_MOTTLE * mottle + _PAINT_GRAIN * grain)[:, None] + (_PAINT_DIRT * mottle)[:, None]
    half_len = box.half[2]
    if box.part == ob.PART_CABIN:
        lo, hi = bottom + 0.06, body_top - 0.07
        in_h = coverage(hgt - (lo + hi) / 2.0, (hi - lo) / 2.0, fp)
        zc = box.centre[2]
        side_win = coverage(lz - zc, half_len - 0.1, fp) * (1.0 - coverage(lz - zc, 0.05, fp))
        screen = coverage(lx, box.half[0] - 0.1, fp)
        win = np.where(side, side_win, np.where(front | back, screen, 0.0)) * in_h
        return (colour * (1.0 - win[:, None]) + _glass(hgt, lo, hi) * win[:, None]).astype(F32)

    if box.part == ob.PART_VAN:
        lo, hi = body_top - 0.8, body_top - 0.15
        in_h = coverage(hgt - (lo + hi) / 2.0, (hi - lo) / 2.0, fp)
        band = np.where(
            side, coverage(lz, half_len - 0.3, fp), np.where(front, coverage(lx, box.half[0] - 0.12, fp), 0.0)
        )
        win = band * in_h
        colour = colour * (1 - win[:, None]) + _glass(hgt, lo, hi) * win[:, None]
    # Body (or van): seams, skirt, wheels on the sides; lights and plate.
    seam = np.zeros_like(lz)
    for at in _SEAMS:
        seam = np.maximum(seam, coverage(lz - at * half_len, _SEAM_HALF_M, fp))
    seam = seam * side * (hgt > _SKIRT_M + 0.1)
    colour = colour * (1.0 - 0.5 * seam)[:, None]
    skirt = coverage(hgt - _SKIRT_M / 2.0, _SKIRT_M / 2.0, fp) * ~top_face
    colour = colour * (1.0 - 0.45 * skirt)[:, None]
    tyre, rim = _wheels(lz, hgt, half_len, fp)
    colour = _mix(colour, _TYRE_COLOUR, tyre * side)
    colour = _mix(colour, _RIM_COLOUR, rim * side)
    half_w = box.half[0]
    lamp_h = body_top - 0.22 if box.part == ob.PART_BODY else 0.75
    lamps = rect_coverage(np.abs(lx) - (half_w - 0.28), hgt - lamp_h, 0.16, 0.06, fp, fp)
    colour = _mix(colour, _HEADLIGHT, lamps * front)
    colour = _mix(colour, _TAILLIGHT, lamps * back)
    grille = rect_coverage(lx, hgt - (lamp_h - 0.08), 0.35, 0.07, fp, fp)
    colour = _mix(colour, _GRILLE, grille * front)
    plate = rect_coverage(lx, hgt - 0.42, 0.26, 0.06, fp, fp)
    colour = _mix(colour, _PLATE, plate * (front | back))
    return np.clip(colour, 0.0, 1.0).astype(F32)


def pedestrian_albedo(
    obj: ob.Movable, box: ob.Box, local: np.ndarray, face: np.ndarray, fp: np.ndarray, tex: TextureSet
) -> np.ndarray:
    """Trousers, shirt, skin and hair on the two pedestrian boxes."""
    hgt = -local[:, 1]
    u, v = _face_uv(local, face)
    shift = F32(obj.key % 983) * F32(0.41)
    noise = 0.1 * tex.fractal.sample(u + shift, v, _CAR_NOISE_TEXEL_M, fp)
    if box.part == ob.PART_HEAD:
        hair = (face == 3) | (face == 5)
        colour = np.where(hair[:, None], _HAIR, _SKIN)
    else:
        legs = hgt < _LEG_FRACTION * (-(box.centre[1] - box.half[1]))
        colour = np.where(legs[:, None], np.asarray(obj.colour2, F32), np.asarray(obj.colour, F32))
    return np.clip(colour * (1.0 + noise)[:, None], 0.0, 1.0).astype(F32)


def object_albedo(
    obj: ob.Movable, box: ob.Box, local: np.ndarray, face: np.ndarray, fp: np.ndarray, tex: TextureSet
) -> np.ndarray:
    """Dispatch to the car or pedestrian material."""
    if box.part in (ob.PART_PEDESTRIAN, ob.PART_HEAD):
        return pedestrian_albedo(obj, box, local, face, fp, tex)
    return car_albedo(obj, box, local, face, fp, tex)


def sky_colour(direction: np.ndarray, pixel_rad: float, tex: TextureSet) -> np.ndarray:
    """Sky radiance for view directions (street frame, any length).

    A gradient from the horizon to the zenith with faint clouds; it depends
    only on the direction, so it sits at infinity in every view.

    Args:
        direction: (n, 3) ray directions.
        pixel_rad: Angle one pixel covers (radians), for prefiltering.
        tex: Noise textures.
    """
    norm = np.linalg.norm(direction, axis=1)
    elevation = -direction[:, 1] / norm
    azimuth = np.arctan2(direction[:, 0], direction[:, 2])
    w = np.clip(elevation / _SKY_GRADIENT_ELEVATION, 0.0, 1.0) ** 0.8
    colour = _mix(np.broadcast_to(_SKY_HORIZON, (len(w), 3)), _SKY_ZENITH, w)
    texel_rad = 1.0 / _CLOUD_TEXELS_PER_RAD
    cloud = tex.fractal.sample(azimuth, elevation, texel_rad, np.full(len(w), pixel_rad, dtype=F32))
    colour = colour + (_CLOUD_AMP * np.clip(cloud - 0.3, 0.0, 2.0))[:, None]
    return np.clip(colour, 0.0, 1.0).astype(F32)
