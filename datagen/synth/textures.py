"""Procedural texture building blocks: periodic noise tiles with mipmaps,
analytic antialiased patterns and integer hashing.

Textures are functions of surface coordinates in metres (fixed to the world
or to an object), so every view of a surface sees the same pattern. To keep
far, oblique surfaces from aliasing, every lookup takes the *footprint* of the
sample: the surface length (metres) one image pixel covers. Noise tiles are
then read from the matching mipmap level and analytic patterns are blurred
over the footprint (or faded to their mean once they are smaller than it).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: Side of a noise tile in texels (a power of two, for the mip chain).
TILE_TEXELS = 512
#: Coarsest mip level is this many texels wide (1: the tile's mean).
_MIN_MIP_TEXELS = 1
#: Grid cell counts of the octaves of the fractal tile and their weight decay.
_FRACTAL_CELLS = (4, 8, 16, 32, 64, 128, 256)
_FRACTAL_PERSISTENCE = 0.65
#: Blur (texels) of the white grain tile, so it is not pure per-texel noise.
_GRAIN_SIGMA_TEXELS = 0.7
#: Width of the remap maps; OpenCV's remap wants 2-D maps under 32767 wide.
_REMAP_COLUMNS = 1024


def _periodic_upsample(grid: np.ndarray, size: int) -> np.ndarray:
    """Bicubic upsampling of a periodic grid to ``size x size`` texels."""
    cells = grid.shape[0]
    scale = size // cells
    pad = 2
    padded = np.pad(grid, pad, mode="wrap")
    big = cv2.resize(padded, ((cells + 2 * pad) * scale,) * 2, interpolation=cv2.INTER_CUBIC)
    return big[pad * scale : pad * scale + size, pad * scale : pad * scale + size]


def fractal_tile(rng: np.random.Generator, size: int = TILE_TEXELS) -> np.ndarray:
    """Periodic multi-octave value noise, zero mean, unit standard deviation."""
    out = np.zeros((size, size), dtype=np.float32)
    amplitude = 1.0
    for cells in _FRACTAL_CELLS:
        grid = rng.standard_normal((cells, cells)).astype(np.float32)
        out += amplitude * _periodic_upsample(grid, size)
        amplitude *= _FRACTAL_PERSISTENCE
    out -= out.mean()
    return (out / out.std()).astype(np.float32)


def grain_tile(rng: np.random.Generator, size: int = TILE_TEXELS) -> np.ndarray:
    """Periodic fine grain (slightly blurred white noise), unit std."""
    white = rng.standard_normal((size, size)).astype(np.float32)
    pad = 4
    blurred = cv2.GaussianBlur(np.pad(white, pad, mode="wrap"), (0, 0), _GRAIN_SIGMA_TEXELS)[pad:-pad, pad:-pad]
    blurred -= blurred.mean()
    return (blurred / blurred.std()).astype(np.float32)


def _remap(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear, wrapping lookup of a 2-D image at 1-D texel coordinates."""
    n = u.size
    rows = -(-n // _REMAP_COLUMNS)
    mx = np.zeros(rows * _REMAP_COLUMNS, dtype=np.float32)
    my = np.zeros(rows * _REMAP_COLUMNS, dtype=np.float32)
    mx[:n] = u
    my[:n] = v
    out = cv2.remap(
        image,
        mx.reshape(rows, _REMAP_COLUMNS),
        my.reshape(rows, _REMAP_COLUMNS),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_WRAP,
    )
    return out.reshape(-1)[:n]


@dataclass(frozen=True)
class MipTexture:
    """A periodic grey texture with a box-filtered mip chain in one atlas.

    Level 0 is the full tile; each next level halves it by averaging 2x2
    texels, so all levels stay periodic. The levels sit side by side in one
    atlas image, each followed by a one-texel wrapped border, so a lookup at
    any level is one bilinear remap with wrapped coordinates.

    Attributes:
        atlas: (TILE_TEXELS + 1, total width) float32 atlas.
        offsets: (L,) float32 x offset of each level in the atlas.
        sizes: (L,) float32 side of each level in texels.
    """

    atlas: np.ndarray
    offsets: np.ndarray
    sizes: np.ndarray

    @classmethod
    def from_tile(cls, tile: np.ndarray) -> "MipTexture":
        """The texture of a square tile whose side is a power of two.

        Args:
            tile: (N, N) grey tile; each mip level halves the previous one, down to one texel.

        Returns:
            The texture with all levels packed into one atlas.
        """
        levels = [tile.astype(np.float32)]
        while levels[-1].shape[0] > _MIN_MIP_TEXELS:
            t = levels[-1]
            h, w = t.shape
            levels.append(t.reshape(h // 2, 2, w // 2, 2).mean(axis=(1, 3)))
        width = sum(lv.shape[1] + 1 for lv in levels)
        atlas = np.zeros((levels[0].shape[0] + 1, width), dtype=np.float32)
        offsets = []
        x = 0
        for lv in levels:
            n = lv.shape[0]
            atlas[: n + 1, x : x + n + 1] = np.pad(lv, ((0, 1), (0, 1)), mode="wrap")
            offsets.append(x)
            x += n + 1
        return cls(
            atlas, np.array(offsets, dtype=np.float32), np.array([lv.shape[0] for lv in levels], dtype=np.float32)
        )

    @property
    def n_levels(self) -> int:
        """Number of mip levels."""
        return len(self.sizes)

    def _lookup(self, u: np.ndarray, v: np.ndarray, level: np.ndarray) -> np.ndarray:
        size = self.sizes[level]
        inv_scale = size / np.float32(TILE_TEXELS)
        x = (u + 0.5) * inv_scale - 0.5
        y = (v + 0.5) * inv_scale - 0.5
        # Wrap into [0, size) (floor-based: np.mod is several times slower).
        x -= np.floor(x / size) * size
        y -= np.floor(y / size) * size
        return _remap(self.atlas, x + self.offsets[level], y)

    def sample(self, u: np.ndarray, v: np.ndarray, texel_m: float, footprint_m: np.ndarray) -> np.ndarray:
        """Trilinear lookup at surface coordinates.

        Args:
            u: (n,) first surface coordinate in metres.
            v: (n,) second surface coordinate in metres.
            texel_m: Size of one level-0 texel on the surface (metres); the
                tile repeats every ``TILE_TEXELS * texel_m`` metres.
            footprint_m: (n,) surface length one sample covers (metres).

        Returns:
            (n,) float32 texture values (mean about 0, std about 1 at level 0;
            coarser levels have less variance, as a blurred image would).
        """
        u = np.asarray(u, dtype=np.float32) / np.float32(texel_m)
        v = np.asarray(v, dtype=np.float32) / np.float32(texel_m)
        top = self.n_levels - 1
        lod = np.log2(np.maximum(footprint_m / np.float32(texel_m), np.float32(1e-6)))
        lod = np.clip(lod, 0.0, top).astype(np.float32)
        base = np.minimum(lod.astype(np.int32), top - 1)
        frac = lod - base
        lower = self._lookup(u, v, base)
        upper = self._lookup(u, v, base + 1)
        return lower + frac * (upper - lower)


@dataclass(frozen=True)
class TextureSet:
    """The noise textures of one scene.

    Attributes:
        fractal: Multi-scale value noise.
        grain: Fine grain.
    """

    fractal: MipTexture
    grain: MipTexture


def build_textures(seed: int) -> TextureSet:
    """Noise textures drawn from their own stream of the scene seed."""
    rng = np.random.default_rng([seed, 0x7E57])
    return TextureSet(MipTexture.from_tile(fractal_tile(rng)), MipTexture.from_tile(grain_tile(rng)))


# --- Analytic antialiased patterns ------------------------------------------


def coverage(distance: np.ndarray, half_width, footprint: np.ndarray) -> np.ndarray:
    """Antialiased inside-ness of a band ``|distance| < half_width``.

    A linear ramp one footprint wide: 1 well inside, 0 well outside, 0.5 on
    the edge. All arguments in the same unit (metres).
    """
    return np.clip((half_width - np.abs(distance)) / footprint + 0.5, 0.0, 1.0)


def rect_coverage(du, dv, half_u, half_v, fu, fv) -> np.ndarray:
    """Antialiased inside-ness of a rectangle centred at (0, 0)."""
    return coverage(du, half_u, fu) * coverage(dv, half_v, fv)


def detail(footprint: np.ndarray, feature_m) -> np.ndarray:
    """Visibility of a pattern of feature size ``feature_m`` (metres).

    1 while a pixel covers at most half a feature, 0 once it covers a whole
    feature; use it to fade a pattern to its mean before it aliases.
    """
    return np.clip(2.0 - 2.0 * footprint / feature_m, 0.0, 1.0)


def line_grid(coord: np.ndarray, period, half_width, footprint: np.ndarray) -> np.ndarray:
    """Coverage of parallel lines at multiples of ``period`` (e.g. joints),
    faded to their mean coverage when they get finer than the footprint.
    """
    phase = np.mod(coord, period)
    dist = np.minimum(phase, period - phase)
    cov = coverage(dist, half_width, footprint)
    mean = 2.0 * half_width / period
    fade = detail(footprint, period)
    return mean + fade * (cov - mean)


def hash01(*keys: np.ndarray) -> np.ndarray:
    """Deterministic pseudo-random values in [0, 1) from integer keys."""
    h = np.uint32(0x9E3779B9)
    for k in keys:
        k = np.asarray(k).astype(np.int64).astype(np.uint32)
        h = (h ^ k) * np.uint32(0x85EBCA6B)
        h = h ^ (h >> np.uint32(13))
        h = h * np.uint32(0xC2B2AE35)
        h = h ^ (h >> np.uint32(16))
    return (h >> np.uint32(8)).astype(np.float32) / np.float32(2**24)
