"""Preview image of one keyframe's mask decision: a labelled grid of panels.

Panels, in reading order (two per row by default):

1. the keyframe, instances filled translucently and outlined: moving
   (accepted) green, static (rejected) red, undecided orange;
2. D_t and 3. D_t^S as colour-mapped inverse depth;
4. the stereo error pe_stereo(x, D_t), 5. the temporal error pe_t'(x, D_t^S),
6. the depth ratio max(D_t/D_t^S, D_t^S/D_t);
7. the moving-pixel map (white moving, grey evidence but static, black no evidence);
8. the auxiliary mask (union of accepted instances) over the keyframe.

Scalar maps use OpenCV's TURBO colour map, whose low end is dark blue, so
invalid pixels, drawn black, stay distinguishable. Error maps are scaled so
that their threshold sits in the middle of the colour map (values from 0 to
twice the threshold); without a threshold, from 0 to the 99th percentile.

:func:`preview_grid` is pure (arrays in, an RGB array out);
:func:`datagen.out.aux_files.preview_bytes` encodes it.
"""

from __future__ import annotations

from typing import Optional, Sequence

import cv2
import numpy as np

from datagen.stages.types import DepthMaps, InstanceRecord, Instances, MovingEvidence
from monorec import CostVolumeConfig

# Inverse-depth range of the colour map (1/m): the cost volume's default.
DEFAULT_INV_DEPTH_RANGE: tuple[float, float] = tuple(CostVolumeConfig().inv_depth_min_max)
DECISION_COLOURS = {  # RGB
    "moving": (40, 220, 60),
    "static": (230, 40, 40),
    "undecided": (255, 160, 0),
}
FILL_ALPHA = 0.4  # opacity of the instance fill over the keyframe
CONTOUR_THICKNESS = 1
INVALID_COLOUR = (0, 0, 0)
STATIC_GREY = 110  # moving map: evidence, not moving
COLOUR_MAP = cv2.COLORMAP_TURBO
THRESHOLD_SPAN = 2.0  # error maps show 0 .. THRESHOLD_SPAN * threshold
FALLBACK_PERCENTILE = 99.0
LABEL_HEIGHT = 18  # pixels of the label strip above each panel
FONT = cv2.FONT_HERSHEY_SIMPLEX
FONT_SCALE = 0.45
FONT_THICKNESS = 1
TEXT_COLOUR = (255, 255, 255)
TEXT_MARGIN = 4
GAP = 2  # pixels between panels

Panel = tuple[str, np.ndarray]  # (label, (H, W, 3) uint8 RGB image)


def preview_grid(
    keyframe: np.ndarray,
    instances: Optional[Instances] = None,
    records: Sequence[InstanceRecord] = (),
    depth: Optional[DepthMaps] = None,
    evidence: Optional[MovingEvidence] = None,
    *,
    stereo_threshold: Optional[float] = None,
    temporal_threshold: Optional[float] = None,
    ratio_threshold: Optional[float] = None,
    inv_depth_range: tuple[float, float] = DEFAULT_INV_DEPTH_RANGE,
    title: Optional[str] = None,
    columns: int = 2,
) -> np.ndarray:
    """The labelled preview grid of one keyframe.

    Args:
        keyframe: (H, W, 3) uint8 RGB.
        instances: the frame's instances (None or empty: none drawn).
        records: the match records (decision per instance id); instances
            without a record are drawn as undecided.
        depth: D_t and D_t^S, or None (panels drawn empty).
        evidence: error maps and moving pixels, or None (panels drawn empty).
        stereo_threshold: t1 (scale of the stereo error map).
        temporal_threshold: t2 (scale of the temporal error map).
        ratio_threshold: t3 (depth-ratio scale).
        inv_depth_range: (near, far) inverse depth (1/m) of the colour map.
        title: text of a strip above the grid (e.g. ``"07 / 000168"``).
        columns: panels per row.

    Returns:
        (h, w, 3) uint8 RGB image.
    """
    _check(keyframe, instances, columns)
    hw = keyframe.shape[:2]
    inst = instances if instances is not None else Instances.empty(*hw)
    decisions = {r.id: r.decision for r in records}
    panels = [_instance_panel(keyframe, inst, decisions)]
    panels += _depth_panels(depth, hw, inv_depth_range)
    panels += _evidence_panels(evidence, hw, stereo_threshold, temporal_threshold, ratio_threshold)
    panels.append(_aux_mask_panel(keyframe, inst, decisions))
    return _grid(panels, hw, columns, title)


def _check(keyframe: np.ndarray, instances: Optional[Instances], columns: int) -> None:
    if keyframe.ndim != 3 or keyframe.shape[2] != 3 or keyframe.dtype != np.uint8:
        raise ValueError(f"keyframe must be (H, W, 3) uint8 RGB, got {keyframe.shape} {keyframe.dtype}")
    if columns < 1:
        raise ValueError(f"columns must be >= 1, got {columns}")
    hw = keyframe.shape[:2]
    if instances is not None and len(instances) and instances.masks.shape[1:] != hw:
        raise ValueError(f"instance masks are {instances.masks.shape[1:]}, the keyframe {hw}")


def _instance_panel(keyframe: np.ndarray, inst: Instances, decisions: dict[int, str]) -> Panel:
    """The keyframe with every instance in its decision's colour (undecided without a record)."""
    colours = [
        DECISION_COLOURS.get(decisions.get(int(i), "undecided"), DECISION_COLOURS["undecided"]) for i in inst.ids
    ]
    return ("instances: moving green, static red, undecided orange", _overlay(keyframe, inst.masks, colours))


def _depth_panels(depth: Optional[DepthMaps], hw, inv_depth_range: tuple[float, float]) -> list[Panel]:
    """D_t and D_t^S as colour-mapped inverse depth (blank without depth)."""
    if depth is None:
        return [("D_t: n/a", _blank(hw)), ("D_t^S: n/a", _blank(hw))]
    near, far = max(inv_depth_range), min(inv_depth_range)
    return [
        ("D_t (inverse depth)", _inverse_depth(depth.temporal, depth.temporal_valid, near, far)),
        ("D_t^S (inverse depth)", _inverse_depth(depth.static, depth.static_valid, near, far)),
    ]


def _evidence_panels(
    evidence: Optional[MovingEvidence],
    hw,
    stereo_threshold: Optional[float],
    temporal_threshold: Optional[float],
    ratio_threshold: Optional[float],
) -> list[Panel]:
    """The three criteria, each scaled by its threshold, and the moving-pixel map (blank without evidence)."""
    if evidence is None:
        return [(name + ": n/a", _blank(hw)) for name in ("stereo error", "temporal error", "depth ratio", "moving")]
    ratio_scale = None if ratio_threshold is None else ratio_threshold - 1.0
    return [
        (
            _error_label("stereo error pe(D_t)", stereo_threshold),
            _scalar(evidence.stereo_error, evidence.stereo_valid, stereo_threshold),
        ),
        (
            _error_label("temporal error pe(D_t^S)", temporal_threshold),
            _scalar(evidence.temporal_error, evidence.temporal_valid, temporal_threshold),
        ),
        (
            _error_label("depth ratio - 1", ratio_scale),
            _scalar(evidence.depth_ratio - 1.0, evidence.ratio_valid, ratio_scale),
        ),
        ("moving: white, static grey, no evidence black", _moving_map(evidence.moving, evidence.evidence)),
    ]


def _aux_mask_panel(keyframe: np.ndarray, inst: Instances, decisions: dict[int, str]) -> Panel:
    """The accepted (moving) instances over the keyframe: the aux mask."""
    chosen = [m for m, i in zip(inst.masks, inst.ids) if decisions.get(int(i)) == "moving"]
    return ("aux mask (accepted instances)", _overlay(keyframe, chosen, [DECISION_COLOURS["moving"]] * len(chosen)))


def _error_label(name: str, threshold: Optional[float]) -> str:
    if threshold is None:
        return f"{name}, 0..p{FALLBACK_PERCENTILE:g}"
    return f"{name}, mid = {threshold:g}"


def _blank(hw) -> np.ndarray:
    return np.zeros((*hw, 3), np.uint8)


def _overlay(image: np.ndarray, masks, colours) -> np.ndarray:
    """Translucent fill and outline of each mask in its colour."""
    out = image.astype(np.float32)
    for mask, colour in zip(masks, colours):
        out[mask] = (1 - FILL_ALPHA) * out[mask] + FILL_ALPHA * np.asarray(colour, np.float32)
    out = np.clip(np.rint(out), 0, 255).astype(np.uint8)
    for mask, colour in zip(masks, colours):
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, contours, -1, tuple(int(c) for c in colour), CONTOUR_THICKNESS)
    return out


def _colour_map(unit: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Values in [0, 1] -> RGB via the colour map; invalid black."""
    u8 = np.rint(np.clip(np.nan_to_num(unit, nan=0.0), 0, 1) * 255).astype(np.uint8)
    rgb = cv2.applyColorMap(u8, COLOUR_MAP)[..., ::-1].copy()
    rgb[~valid] = INVALID_COLOUR
    return rgb


def _inverse_depth(depth: np.ndarray, valid: np.ndarray, near: float, far: float) -> np.ndarray:
    """Depth in metres -> colour-mapped inverse depth (near bright), invalid black."""
    valid = valid & np.isfinite(depth) & (depth > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(valid, 1.0 / np.where(valid, depth, 1.0), 0.0)
    return _colour_map((inv - far) / (near - far), valid)


def _scalar(values: np.ndarray, valid: np.ndarray, threshold: Optional[float]) -> np.ndarray:
    valid = valid & np.isfinite(values)
    if threshold is not None and threshold > 0:
        top = THRESHOLD_SPAN * threshold
    else:
        top = float(np.percentile(values[valid], FALLBACK_PERCENTILE)) if valid.any() else 1.0
        top = top if top > 0 else 1.0
    return _colour_map(values / top, valid)


def _moving_map(moving: np.ndarray, evidence: np.ndarray) -> np.ndarray:
    out = np.zeros((*moving.shape, 3), np.uint8)
    out[evidence] = STATIC_GREY
    out[moving & evidence] = 255
    return out


def _label(panel: np.ndarray, text: str) -> np.ndarray:
    """The panel with a label strip above it."""
    strip = np.zeros((LABEL_HEIGHT, panel.shape[1], 3), np.uint8)
    baseline = LABEL_HEIGHT - (LABEL_HEIGHT - cv2.getTextSize(text, FONT, FONT_SCALE, FONT_THICKNESS)[0][1]) // 2
    cv2.putText(strip, text, (TEXT_MARGIN, baseline), FONT, FONT_SCALE, TEXT_COLOUR, FONT_THICKNESS, cv2.LINE_AA)
    return np.concatenate([strip, panel], axis=0)


def _grid(panels: list[Panel], hw, columns: int, title: Optional[str]) -> np.ndarray:
    cells = [_label(p, text) for text, p in panels]
    ch, cw = cells[0].shape[:2]
    rows = -(-len(cells) // columns)
    out = np.zeros((rows * ch + (rows - 1) * GAP, columns * cw + (columns - 1) * GAP, 3), np.uint8)
    for k, cell in enumerate(cells):
        r, c = divmod(k, columns)
        out[r * (ch + GAP) : r * (ch + GAP) + ch, c * (cw + GAP) : c * (cw + GAP) + cw] = cell
    if title:
        out = np.concatenate([_label(np.zeros((0, out.shape[1], 3), np.uint8), title), out], axis=0)
    return out
