"""A picture of a point cloud without a 3-D viewer: a top-down view and a view from behind the first camera.

Both views are drawn in the frame of the first camera of the path (x right,
y down, z forward; "up" is -y), so they look the same whatever world frame
the poses use:

* **top-down**: x to the right, z (forward) up the image, equal scale on
  both axes, fitted to the 0.5-99.5 percentiles of the points and the camera
  path; where several points fall in one pixel, the highest is shown;
* **behind**: a pinhole camera :data:`BEHIND_BACK` m behind and
  :data:`BEHIND_UP` m above the first camera, looking forward and pitched
  down by :data:`BEHIND_PITCH_DEG`; the nearest point of each pixel is shown.

Points are coloured by their RGB; the camera path is drawn on both (a line
through the camera centres, the first camera as a larger dot). The points are
read in chunks (the PLY is memory-mapped), so a large cloud needs little
memory. Pure numpy and PIL.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Sequence, Union

import numpy as np
from PIL import Image, ImageDraw

from base import write_bytes_atomic

PANEL = 640  # pixels: side of the top-down panel, width of the behind panel
BEHIND_HEIGHT = PANEL  # pixels
BEHIND_BACK = 4.0  # metres behind the first camera
BEHIND_UP = 2.5  # metres above it
BEHIND_PITCH_DEG = 8.0  # looking down by this much
BEHIND_FOCAL = 1.0  # focal length as a share of the panel width (53 degrees across, about a KITTI camera's)
BOUNDS_PERCENTILES = (0.5, 99.5)  # of the points, for the top-down extent
BOUNDS_SAMPLE = 200_000  # points sampled (evenly) for the extent
MARGIN = 0.05  # of the extent, on each side
CHUNK = 1 << 20  # points rendered at a time
TITLE_H = 18  # pixels above each panel for its title
BACKGROUND = (24, 24, 24)
PATH_COLOUR = (255, 64, 64)
TEXT_COLOUR = (230, 230, 230)

PathLike = Union[str, Path]


def _in_first_camera(vertices: np.ndarray, first_pose: np.ndarray) -> np.ndarray:
    """(N, 3) float64 points of the structured ``vertices`` in the first camera's frame."""
    world = np.stack([vertices["x"], vertices["y"], vertices["z"]], axis=1).astype(np.float64)
    rotation, origin = first_pose[:3, :3].astype(np.float64), first_pose[:3, 3].astype(np.float64)
    return (world - origin) @ rotation


def _colours(vertices: np.ndarray) -> np.ndarray:
    return np.stack([vertices["red"], vertices["green"], vertices["blue"]], axis=1)


def _splat(image: np.ndarray, best: np.ndarray, pixel: np.ndarray, key: np.ndarray, colour: np.ndarray) -> None:
    """Per pixel, keep the point of smallest ``key`` seen so far (``best`` holds the keys, inf = empty)."""
    if not len(pixel):
        return
    order = np.lexsort((key, pixel))
    pixel, key, colour = pixel[order], key[order], colour[order]
    first = np.r_[True, pixel[1:] != pixel[:-1]]
    pixel, key, colour = pixel[first], key[first], colour[first]
    flat_best = best.reshape(-1)
    better = key < flat_best[pixel]
    flat_best[pixel[better]] = key[better]
    image.reshape(-1, 3)[pixel[better]] = colour[better]


class _TopDown:
    def __init__(self, sample: np.ndarray, cameras: np.ndarray):
        xz = np.concatenate([sample[:, [0, 2]], cameras[:, [0, 2]]]) if len(sample) else cameras[:, [0, 2]]
        low, high = np.percentile(xz, BOUNDS_PERCENTILES, axis=0) if len(sample) else (xz.min(0), xz.max(0))
        low = np.minimum(low, cameras[:, [0, 2]].min(0))
        high = np.maximum(high, cameras[:, [0, 2]].max(0))
        span = np.maximum(high - low, 1.0)
        low, span = low - MARGIN * span, span * (1 + 2 * MARGIN)
        self.scale = (PANEL - 1) / span.max()
        self.offset = low - (span.max() - span) / 2  # centre the shorter axis

    def pixels(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(col, row) float pixel coordinates and a valid flag."""
        col = (points[:, 0] - self.offset[0]) * self.scale
        row = (PANEL - 1) - (points[:, 2] - self.offset[1]) * self.scale
        return np.stack([col, row], axis=1), np.ones(len(points), bool)


class _Behind:
    def __init__(self) -> None:
        pitch = np.deg2rad(BEHIND_PITCH_DEG)
        # Rows: the virtual camera's axes in first-camera coordinates (pitched down about x).
        self.rotation = np.array(
            [[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]], np.float64
        )
        self.centre = np.array([0.0, -BEHIND_UP, -BEHIND_BACK])
        self.focal = BEHIND_FOCAL * PANEL
        self.principal = np.array([PANEL / 2, BEHIND_HEIGHT / 2])

    def depth_and_pixels(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cam = (points - self.centre) @ self.rotation.T
        z = cam[:, 2]
        ok = z > 0.1
        uv = np.full((len(points), 2), -1.0)
        uv[ok] = cam[ok, :2] / z[ok, None] * self.focal + self.principal
        return z, uv, ok


def render_preview(vertices: np.ndarray, camera_poses: Sequence[np.ndarray]) -> np.ndarray:
    """Render the two views of a cloud side by side.

    Args:
        vertices: structured array with fields x, y, z (metres, world frame)
            and red, green, blue (uint8), e.g. :func:`monorec.ply.read_ply`.
        camera_poses: (4, 4) camera-to-world poses of the path, in order (at least one).

    Returns:
        (h, w, 3) uint8 RGB.
    """
    if not len(camera_poses):
        raise ValueError("need at least one camera pose to render a preview")
    first = np.asarray(camera_poses[0], np.float64)
    cameras = np.stack([np.asarray(p, np.float64)[:3, 3] for p in camera_poses])
    cameras = (cameras - first[:3, 3]) @ first[:3, :3]
    step = max(1, len(vertices) // BOUNDS_SAMPLE)
    top = _TopDown(_in_first_camera(vertices[::step], first), cameras)
    behind = _Behind()
    top_img = np.full((PANEL, PANEL, 3), BACKGROUND, np.uint8)
    top_best = np.full((PANEL, PANEL), np.inf)
    back_img = np.full((BEHIND_HEIGHT, PANEL, 3), BACKGROUND, np.uint8)
    back_best = np.full((BEHIND_HEIGHT, PANEL), np.inf)
    for start in range(0, len(vertices), CHUNK):
        chunk = vertices[start : start + CHUNK]
        points, colour = _in_first_camera(chunk, first), _colours(chunk)
        uv, _ = top.pixels(points)
        pixel, inside = _pixel_index(uv, PANEL, PANEL)
        _splat(top_img, top_best, pixel[inside], points[inside, 1], colour[inside])  # smallest y = highest
        z, uv, ok = behind.depth_and_pixels(points)
        pixel, inside = _pixel_index(uv, BEHIND_HEIGHT, PANEL)
        inside &= ok
        _splat(back_img, back_best, pixel[inside], z[inside], colour[inside])
    top_pil, back_pil = Image.fromarray(top_img), Image.fromarray(back_img)
    _draw_path(top_pil, top.pixels(cameras)[0])
    z, uv, ok = behind.depth_and_pixels(cameras)
    _draw_path(back_pil, uv[ok])
    canvas = Image.new("RGB", (2 * PANEL, 2 * TITLE_H + PANEL), BACKGROUND)
    canvas.paste(top_pil, (0, TITLE_H))
    canvas.paste(back_pil, (PANEL, TITLE_H))
    draw = ImageDraw.Draw(canvas)
    draw.text((4, 3), f"top-down, first camera's frame ({len(vertices)} points)", fill=TEXT_COLOUR)
    draw.text(
        (PANEL + 4, 3), f"from {BEHIND_BACK:g} m behind, {BEHIND_UP:g} m above the first camera", fill=TEXT_COLOUR
    )
    draw.text((4, TITLE_H + PANEL + 3), "red: camera path (large dot: first camera)", fill=TEXT_COLOUR)
    return np.asarray(canvas)


def _pixel_index(uv: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Row-major pixel index of float (col, row) coordinates (nearest pixel) and whether it is inside."""
    col, row = np.rint(uv[:, 0]).astype(np.int64), np.rint(uv[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    return np.where(inside, row * width + col, 0), inside


def _draw_path(image: Image.Image, uv: np.ndarray) -> None:
    draw = ImageDraw.Draw(image)
    points = [(float(u), float(v)) for u, v in uv]
    if len(points) > 1:
        draw.line(points, fill=PATH_COLOUR, width=2)
    for i, (u, v) in enumerate(points):
        r = 4 if i == 0 else 1.5
        draw.ellipse((u - r, v - r, u + r, v + r), fill=PATH_COLOUR)


def write_preview(path: PathLike, image: np.ndarray) -> Path:
    """Write an (h, w, 3) uint8 RGB image as PNG, atomically."""
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    return write_bytes_atomic(path, buf.getvalue())
