"""Small TUM RGB-D and TUM-Mono sequences written by the tests (importable: tests/ is on the path).

The writers take the values a test checks by hand (image times, pixels,
depth values, poses); the ``*_scene`` helpers fill them with a seeded,
textured sequence for the command-level tests.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np
from PIL import Image

COMMENTS = ("# colour images", "# file: 'fake.bag'", "# timestamp filename")
POSE_COMMENTS = ("# ground truth trajectory", "# file: 'fake.bag'", "# timestamp tx ty tz qx qy qz qw")
IDENTITY_Q = (0.0, 0.0, 0.0, 1.0)


def write_tum_rgbd(
    seq: Path,
    images: Mapping[float, np.ndarray],
    poses: Sequence[Sequence[float]],
    depths: Optional[Mapping[float, np.ndarray]] = None,
) -> Path:
    """A TUM RGB-D sequence folder: rgb/, depth/, rgb.txt, depth.txt, groundtruth.txt.

    Args:
        seq: the sequence folder (created).
        images: time -> (H, W, 3) uint8 colour image.
        poses: ``(t, tx, ty, tz, qx, qy qz, qw)`` rows of groundtruth.txt.
        depths: time -> (H, W) uint16 depth values (metres * 5000 / 1.035), or None for no depth.txt.
    """
    (seq / "rgb").mkdir(parents=True, exist_ok=True)
    lines = list(COMMENTS)
    for t, image in sorted(images.items()):
        Image.fromarray(image).save(seq / "rgb" / f"{t:.6f}.png")
        lines.append(f"{t:.6f} rgb/{t:.6f}.png")
    (seq / "rgb.txt").write_text("\n".join(lines) + "\n")
    if depths is not None:
        (seq / "depth").mkdir(exist_ok=True)
        lines = ["# depth maps", "# file: 'fake.bag'", "# timestamp filename"]
        for t, values in sorted(depths.items()):
            Image.fromarray(values.astype(np.uint16)).save(seq / "depth" / f"{t:.6f}.png")
            lines.append(f"{t:.6f} depth/{t:.6f}.png")
        (seq / "depth.txt").write_text("\n".join(lines) + "\n")
    rows = [" ".join(f"{v:.9f}" for v in row) for row in poses]
    (seq / "groundtruth.txt").write_text("\n".join([*POSE_COMMENTS, *rows]) + "\n")
    return seq


def write_tum_mono(
    seq: Path,
    images: Mapping[int, np.ndarray],
    times: Mapping[int, float],
    poses: Sequence[Sequence[float]],
    camera: str = "Pinhole 0.5 0.75 0.5 0.5 0",
    response: Optional[np.ndarray] = None,
) -> Path:
    """A TUM-Mono sequence folder: images/ (8-bit grey JPEGs, quality 100), times, camera, pcalib, result.txt.

    Args:
        seq: the sequence folder (created).
        images: id -> (H, W) uint8 grey image.
        times: id -> time (seconds); every id gets a times.txt line (exposure 10 ms).
        poses: ``(t, tx, ty, tz, qx, qy, qz, qw)`` rows of DSO's result.txt.
        camera: the first line of camera.txt.
        response: (256,) pcalib values; default the gamma-2 response ``255 (j / 255)^2``.
    """
    (seq / "images").mkdir(parents=True, exist_ok=True)
    for i, image in images.items():
        Image.fromarray(image).save(seq / "images" / f"{i:05d}.jpg", quality=100)
    (seq / "times.txt").write_text("".join(f"{i:05d} {t:.6f} 10.0\n" for i, t in sorted(times.items())))
    (seq / "camera.txt").write_text(f"{camera}\n640 480\ncrop\n640 480\n")
    g = gamma_response() if response is None else response
    (seq / "pcalib.txt").write_text(" ".join(f"{v:.6f}" for v in g) + "\n")
    (seq / "result.txt").write_text("".join(" ".join(f"{v:.9f}" for v in row) + "\n" for row in poses))
    return seq


def gamma_response() -> np.ndarray:
    """A known non-linear response: G(j) = 255 (j / 255)^2."""
    return 255.0 * (np.arange(256) / 255.0) ** 2


def textured(rng: np.random.Generator, hw: tuple[int, int], channels: int = 3) -> np.ndarray:
    """A seeded image of 4 x 4 pixel blocks (texture for the cost volume), uint8."""
    h, w = hw
    blocks = rng.integers(30, 225, size=((h + 3) // 4, (w + 3) // 4, channels), dtype=np.uint8)
    image = np.repeat(np.repeat(blocks, 4, axis=0), 4, axis=1)[:h, :w]
    return image if channels == 3 else image[..., 0]


def tum_rgbd_scene(
    seq: Path, frames: int = 8, hw: tuple[int, int] = (96, 128), seed: int = 0, depth_m: float = 2.0
) -> Path:
    """A textured TUM RGB-D sequence: images at 30 Hz, depth 4 ms later (a border unknown), poses at 100 Hz.

    ``depth_m`` 0 writes depth PNGs without a single known pixel.
    """
    rng = np.random.default_rng(seed)
    times = [10.0 + i / 30 for i in range(frames)]
    depth = np.full(hw, round(depth_m * 5000 / 1.035), np.uint16)
    depth[:4], depth[:, :4] = 0, 0
    poses = [(10.0 + k / 100, 0.01 * k, 0.0, 0.0, *IDENTITY_Q) for k in range(-2, frames * 4)]
    return write_tum_rgbd(
        seq,
        {t: textured(rng, hw) for t in times},
        poses,
        {t + 0.004: depth for t in times},
    )


def tum_mono_scene(seq: Path, frames: int = 10, hw: tuple[int, int] = (96, 128), seed: int = 0) -> Path:
    """A textured TUM-Mono sequence at 20 Hz; frame 0 has no DSO pose (before initialisation)."""
    rng = np.random.default_rng(seed)
    times = {i: 5.0 + i / 20 for i in range(frames)}
    poses = [(times[i], 0.02 * i, 0.0, 0.0, *IDENTITY_Q) for i in range(1, frames)]
    return write_tum_mono(seq, {i: textured(rng, hw, 1) for i in times}, times, poses, "Pinhole 0.8 1.07 0.5 0.5 0")
