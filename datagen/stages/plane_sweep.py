"""The SSIM plane sweep of the classical depth backend, with OpenCV on row strips.

The same scores as the network's cost volume (:mod:`monorec.cost_volume`,
paper eq. 2-3), computed for one keyframe on the CPU: every temporal frame is
warped into the keyframe for each fronto-parallel plane of the sweep, and each
pixel gets the 3x3 SSIM of each colour channel against the keyframe, weighted
over R, G, B with (5, 16, 11)/32 and averaged over a 3x3 window with zero
padding. Where the network stores the error ``pe = (1 - SSIM) / 2`` this
module stores the *score* ``q = 1 - 2 pe`` (the single-frame volume before
its validity mask), in [-1, 1], higher is better.

Why it is fast (docs/mask-rule.md has the figures): a plane at depth d maps
the keyframe onto a frame by a homography, so ``cv2.warpPerspective`` (SIMD,
no coordinate maps in memory) warps each plane; the keyframe's SSIM terms
are computed once; the image is processed in strips of rows, all planes of
one strip before the next, so that the twenty-odd passes of SSIM arithmetic
per plane run on data that stays in the CPU cache instead of streaming
megabytes through memory per pass; every pass writes over an array it no
longer needs (fewer arrays, more of them cached); and a strip computes only
the columns that its pixels seen by the frame need. The strips are
independent: an executor runs them side by side.

The scores equal the network's ``1 - 2 pe`` to float32 rounding (another
order of operations: at most 1.5e-5 on the tests' random scenes, which allow
1e-3) wherever the pixel is valid; the outermost rows and columns of the
image (never valid) and invalid pixels hold other finite values.

Conventions of the network kept here (docs/design.md): pixel ``u`` of a frame
is read at ``u * W / (W - 1) - 0.5`` (the official grid normalisation with
``align_corners=False``), zero padding outside the frame in the network's
[-0.5, 0.5] (mid-grey in the [0, 1] the SSIM sees), reflection padding
of the SSIM windows, and the validity of the official border-mask warp: a
pixel counts for a frame when its warp lands strictly inside
``(r - 1, W - r) x (r - 1, H - r)`` at every depth, ``r = patch_size // 2 + 1``,
and it lies ``r`` pixels inside the keyframe. Along the sweep a pixel's
sample moves on a straight line (the homogeneous point is linear in 1/d), so
"at every depth" is "at the nearest and the farthest depth" when the point
stays in front of the frame's camera (which is also required here; the
network does not test it).
"""

from __future__ import annotations

import functools
import threading
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

C1 = 0.01**2  # SSIM constants (images in [0, 1])
C2 = 0.03**2
WINDOW = 9  # 3 x 3 SSIM window: sums S = 9 mean
CHANNEL_WEIGHTS = (5 / 32, 16 / 32, 11 / 32)  # R, G, B (the network's)
STRIP_ROWS = 32  # rows per strip: a strip's ~30 float32 planes (~2 MiB at 512 columns) stay near a 2 MiB L2 cache
UINT8_SCALE = np.float32(1 / 255)
_ONES3 = np.ones(3, np.float32)
_THIRDS = np.full(3, 1 / 3, np.float32)
# The network warps images in [-0.5, 0.5] with zero padding: outside a frame is mid-grey in [0, 1].
OUTSIDE = (0.5, 0.5, 0.5, 0.5)


@dataclass(frozen=True)
class SweepScores:
    """The per-frame plane-sweep scores of one keyframe. F frames, D depth steps.

    Attributes:
        scores: (F, D, H, W) float32 ``1 - 2 pe`` in [-1, 1] (higher is
            better), index 0 the farthest depth; meaningless where invalid,
            but finite (later filters multiply them by 0 there).
        valid: (F, H, W) bool, pixels each frame sees at every depth step.
    """

    scores: np.ndarray
    valid: np.ndarray


def plane_homographies(
    intrinsics: np.ndarray, keyframe_pose: np.ndarray, frame_pose: np.ndarray, depths: Sequence[float], hw: tuple
) -> np.ndarray:
    """Keyframe pixel -> frame sample position for fronto-parallel planes at ``depths``.

    Args:
        intrinsics: (4, 4) pixels of the target size, shared by both views.
        keyframe_pose: (4, 4) camera-to-world of the keyframe.
        frame_pose: (4, 4) camera-to-world of the frame.
        depths: (D,) plane depths in metres.
        hw: (H, W) image size.

    Returns:
        (D, 3, 3) float64 homographies G: the keyframe pixel (x, y, 1) is
        sampled in the frame at ``G [x, y, 1]`` (homogeneous, OpenCV pixel
        coordinates, the official ``u * W / (W - 1) - 0.5`` included).
    """
    h, w = hw
    k = np.asarray(intrinsics, np.float64)
    rel = np.linalg.inv(np.asarray(frame_pose, np.float64)) @ np.asarray(keyframe_pose, np.float64)
    projection = (k @ rel)[:3]
    m = projection[:, :3] @ np.linalg.inv(k[:3, :3])
    # At depth d the pixel lands at d * m p + t = d (m + t e3^T / d) p: scale-free, m + t e3^T / d.
    planes = np.repeat(m[None], len(depths), axis=0)
    planes[:, :, 2] += projection[:, 3][None, :] / np.asarray(depths, np.float64)[:, None]
    official = np.array([[w / (w - 1), 0, -0.5], [0, h / (h - 1), -0.5], [0, 0, 1]])
    return official @ planes


def sweep_validity(homographies: np.ndarray, hw: tuple, radius: int) -> np.ndarray:
    """(H, W) bool: pixels whose warp stays strictly inside the frame's valid area at every depth.

    Args:
        homographies: (D, 3, 3) from :func:`plane_homographies`, depth-ordered
            (the first and last are the sweep's ends).
        hw: (H, W).
        radius: border of invalid pixels (``patch_size // 2 + 1``), in the
            keyframe and in the frame.
    """
    h, w = hw
    xs = np.arange(w, dtype=np.float64)[None, :]
    ys = np.arange(h, dtype=np.float64)[:, None]
    ok = np.zeros((h, w), bool)
    ok[radius : h - radius, radius : w - radius] = True
    for g in (homographies[0], homographies[-1]):
        x, y, z = ((g[i, 0] * xs + g[i, 2]) + g[i, 1] * ys for i in range(3))
        ok &= z > 0
        z = np.where(z > 0, z, 1.0)
        u, v = x / z, y / z
        ok &= (u > radius - 1) & (u < w - radius) & (v > radius - 1) & (v < h - radius)
    return ok


HALO = 2  # rows and columns around a strip: one for the SSIM window, one for the patch mean
COLUMN_MULTIPLE = 16  # a strip computes the columns its valid pixels need, rounded out to this


class _Keyframe:
    """The keyframe's SSIM terms, (3, H, W) float32 planes each, and their copy per strip (with a halo of rows).

    A strip's copy (3, rows + 2 HALO, W) is contiguous per plane, so that any
    column crop of it flattens to one evenly strided (3 n, w) array, which is
    what OpenCV's element-wise functions take.
    """

    def __init__(self, keyframe: np.ndarray) -> None:
        y = np.ascontiguousarray(keyframe.transpose(2, 0, 1), dtype=np.float32) * UINT8_SCALE  # (3, H, W)
        box = lambda t: np.stack([cv2.sepFilter2D(c, -1, _ONES3, _ONES3, borderType=cv2.BORDER_REFLECT_101) for c in t])
        sy, syy = box(y), box(y * y)
        terms = {
            "y18": 2 * WINDOW * y,  # sum(x * 18 y) = 18 S_xy
            "two_sy": 2 * sy,
            "sy2_c1": sy * sy + WINDOW**2 * C1,
            "k1": WINDOW * syy + WINDOW**2 * (C1 + C2),
        }
        self.terms = terms

    def strip(self, r0: int, r1: int) -> dict[str, np.ndarray]:
        """Contiguous copies of keyframe rows r0 - HALO .. r1 + HALO - 1, (3, n, W) each.

        Rows above the first and below the last are replicated edge rows (the
        halo of the first and last strip).
        """
        h = next(iter(self.terms.values())).shape[1]
        rows = np.clip(np.arange(r0 - HALO, r1 + HALO), 0, h - 1)
        if rows[0] == r0 - HALO and rows[-1] == r1 + HALO - 1:  # no edge row: one slice copy
            return {n: np.ascontiguousarray(t[:, r0 - HALO : r1 + HALO]) for n, t in self.terms.items()}
        return {n: np.take(t, rows, axis=1) for n, t in self.terms.items()}


def _flat(x: np.ndarray) -> np.ndarray:
    """(P, n, w) -> (P n, w), a view: the planes' rows must be evenly strided."""
    flat = x.reshape(-1, x.shape[-1])
    if not np.may_share_memory(flat, x):
        raise AssertionError("planes must flatten to a view")
    return flat


def _strips(height: int, rows: int) -> list[tuple[int, int]]:
    return [(r0, min(r0 + rows, height)) for r0 in range(0, height, rows)]


def _column_span(valid: np.ndarray, width: int) -> tuple[int, int] | None:
    """Columns [c0, c1) a strip must compute for its valid pixels (``valid`` (rows, W)), or None.

    ``HALO`` columns on each side (the SSIM window and the patch mean), rounded
    out to multiples of ``COLUMN_MULTIPLE``; the scores of the halo columns
    are not kept.
    """
    cols = np.flatnonzero(valid.any(axis=0))
    if cols.size == 0:
        return None
    c0 = max(0, (int(cols[0]) - HALO) // COLUMN_MULTIPLE * COLUMN_MULTIPLE)
    c1 = min(width, -(-(int(cols[-1]) + 1 + HALO) // COLUMN_MULTIPLE) * COLUMN_MULTIPLE)
    return c0, c1


class _Scratch:
    """One thread's scratch memory; :meth:`views` carves the arrays of one strip crop out of it."""

    def __init__(self) -> None:
        self._flat: dict[str, np.ndarray] = {}

    def _take(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        size = int(np.prod(shape))
        buf = self._flat.get(name)
        if buf is None or buf.size < size:
            buf = self._flat[name] = np.empty(size, np.float32)
        return buf[:size].reshape(shape)

    def views(self, rows: int, width: int) -> "_StripViews":
        n = rows + 2 * HALO
        return _StripViews(
            self._take("warped", (n, width, 4)),
            self._take("stack", (3, 3, n, width)),
            self._take("temp", (3, n, width)),
            self._take("junk", (n, width)),
            self._take("weighted", (n - 2, width)),
            self._take("mean", (n - 2, width)),
        )


class _StripViews:
    """The arrays of one strip crop (n = rows + 2 HALO rows, w columns), flat where OpenCV needs 2-D.

    ``stack`` holds x, x^2 and 18 x y, each (3, n, w) planes, then (in place)
    their 3x3 window sums, then the formula's terms; the fewer arrays, the
    more of them stay in the CPU cache.
    """

    def __init__(self, warped, stack, temp, junk, weighted, mean) -> None:
        self.warped, self.weighted, self.mean = warped, weighted, mean
        self.planes = [stack[0, c] for c in range(3)] + [junk]  # where the warp's channels go
        self.x, self.xx, self.xy = (_flat(q) for q in stack)
        # All nine planes as one (9 n, w) image for one 3x3 sum: rows where two planes meet are halo rows.
        self.all = stack.reshape(-1, stack.shape[-1])
        self.temp = _flat(temp)
        self.ssim = temp  # (3, n, w): the result


def ssim_sweep(
    keyframe: np.ndarray,
    frames: Sequence[np.ndarray],
    homographies: Sequence[np.ndarray],
    *,
    radius: int = 2,
    channel_weights: Sequence[float] = CHANNEL_WEIGHTS,
    strip_rows: int = STRIP_ROWS,
    executor: Executor | None = None,
    out: np.ndarray | None = None,
) -> SweepScores:
    """3x3 SSIM plane-sweep scores of a keyframe against F frames.

    Args:
        keyframe: (H, W, 3) uint8 RGB.
        frames: F images (H, W, 3) uint8 RGB.
        homographies: per frame (D, 3, 3) from :func:`plane_homographies`.
        radius: the invalid border (``patch_size // 2 + 1`` of a 3x3 patch: 2).
        channel_weights: weights of R, G, B (sum 1).
        strip_rows: rows per strip (speed only: results do not depend on it
            beyond float rounding).
        executor: runs the strips side by side (OpenCV releases the GIL);
            None = one after the other in this thread. The result is the same.
        out: a (F, D, H, W) float32 array to hold the scores (overwritten),
            or None for a new one.

    Returns:
        :class:`SweepScores`.
    """
    h, w = keyframe.shape[:2]
    if h < 2 * radius + 1 or w < 2 * radius + 1:
        raise ValueError(f"image of {h} x {w} pixels is too small for a sweep with a border of {radius}")
    n_depths = len(homographies[0])
    key = _Keyframe(keyframe)
    # Rows of a strip no pixel of which a frame sees keep a score of 0 (finite: no NaN spreads later).
    shape = (len(frames), n_depths, h, w)
    if out is None:
        scores = np.zeros(shape, np.float32)
    elif out.shape != shape or out.dtype != np.float32:
        raise ValueError(f"out must be a float32 array of shape {shape}, got {out.dtype} {out.shape}")
    else:
        scores = out
        scores.fill(0)
    valid = np.stack([sweep_validity(planes, (h, w), radius) for planes in homographies])
    sources = [_four_channels(f) for f in frames]
    weights = tuple(float(c) for c in channel_weights)
    local = threading.local()

    def strip(r0: int, r1: int) -> None:
        scratch = getattr(local, "scratch", None) or _Scratch()
        local.scratch = scratch
        terms = key.strip(r0, r1)
        for f, (source, planes) in enumerate(zip(sources, homographies)):
            span = _column_span(valid[f, r0:r1], w)
            if span is not None:
                _sweep_strip(source, planes, terms, (r0, r1), span, weights, scratch, scores[f])

    jobs = [functools.partial(strip, r0, r1) for r0, r1 in _strips(h, strip_rows)]
    if executor is None:
        for job in jobs:
            job()
    else:
        for future in [executor.submit(job) for job in jobs]:
            future.result()
    return SweepScores(scores, valid)


def _four_channels(frame: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 -> (H, W, 4) float32 in [0, 1] (OpenCV warps 4 channels faster than 3; the 4th is unused)."""
    out = np.empty((*frame.shape[:2], 4), np.float32)
    np.multiply(frame, UINT8_SCALE, out=out[..., :3], dtype=np.float32)
    out[..., 3] = out[..., 0]
    return out


def _sweep_strip(source, planes, terms: dict, rows, span, weights, scratch: _Scratch, out: np.ndarray) -> None:
    """Scores of one frame for keyframe rows r0 .. r1 - 1 at every depth, into ``out`` (D, H, W)."""
    (r0, r1), (c0, c1) = rows, span
    v = scratch.views(r1 - r0, c1 - c0)
    k = {n: _flat(t[:, :, c0:c1]) for n, t in terms.items()}
    s = [v.ssim[c, 1:-1] for c in range(3)]  # rows r0 - 1 .. r1: their window sums are right
    wr, wg, wb = weights
    # Keyframe rows r0 - HALO .. r1 + HALO - 1 and columns c0 ..: shift the destination by (c0, r0 - HALO).
    shift = np.array([[1.0, 0, c0], [0, 1.0, r0 - HALO], [0, 0, 1.0]])
    keep = out[:, r0:r1, c0 + HALO : c1 - HALO]
    for d, g in enumerate(planes):
        _strip_ssim(source, g @ shift, k, v)
        cv2.addWeighted(s[0], wr, s[1], wg, 0.0, dst=v.weighted)
        cv2.scaleAdd(s[2], wb, v.weighted, dst=v.weighted)
        # 3x3 mean with zero padding (the network's patch average): 1 - 2 pe.
        cv2.sepFilter2D(v.weighted, -1, _THIRDS, _THIRDS, dst=v.mean, borderType=cv2.BORDER_CONSTANT)
        keep[d] = v.mean[1:-1, HALO:-HALO]


def _strip_ssim(source: np.ndarray, g: np.ndarray, key: dict, v: _StripViews) -> None:
    """SSIM per channel of one warped strip crop, into ``v.ssim`` (3, n, w).

    Right except in the first and last row and column (their window reaches
    past the strip, or into the next channel's row), which may even be inf.
    """
    n, w = v.warped.shape[:2]
    cv2.warpPerspective(
        source,
        g,
        (w, n),
        dst=v.warped,
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=OUTSIDE,
    )
    cv2.split(v.warped, v.planes)
    cv2.multiply(v.x, v.x, dst=v.xx)
    cv2.multiply(v.x, key["y18"], dst=v.xy)
    # In place (OpenCV's separable filter buffers its rows): x, x^2, 18 x y become their window sums.
    cv2.sepFilter2D(v.all, -1, _ONES3, _ONES3, dst=v.all, borderType=cv2.BORDER_REFLECT_101)
    sx, sxx, sxy, p = v.x, v.xx, v.xy, v.temp
    # SSIM on window sums, numerator and denominator scaled by 81^2 (monorec/ssim.py):
    # (2 Sx Sy + 81 C1)(18 Sxy - 2 Sx Sy + 81 C2) / ((Sx^2 + Sy^2 + 81 C1)(9 Sxx - Sx^2 + 9 Syy - Sy^2 + 81 C2)),
    # each term written over a sum it no longer needs.
    cv2.multiply(sx, key["two_sy"], dst=p)  # 2 Sx Sy
    cv2.addWeighted(sxy, 1.0, p, -1.0, WINDOW**2 * C2, dst=sxy)
    cv2.add(p, WINDOW**2 * C1, dst=p)
    cv2.multiply(p, sxy, dst=p)  # numerator
    cv2.multiply(sx, sx, dst=sx)
    cv2.add(sx, key["sy2_c1"], dst=sx)  # first factor of the denominator
    cv2.scaleAdd(sxx, float(WINDOW), key["k1"], dst=sxx)
    cv2.subtract(sxx, sx, dst=sxx)  # 9 Sxx - Sx^2 + 9 Syy - Sy^2 + 81 C2
    cv2.multiply(sx, sxx, dst=sx)
    cv2.divide(p, sx, dst=p)
