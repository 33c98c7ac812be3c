"""The public entry point: render a synthetic sequence with ground truth."""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from base import write_text_atomic
from datagen.readers.depth_targets import encode_dvso, encode_lidar
from datagen.synth import writer
from datagen.synth.kitti import format_calib, format_poses, format_times
from datagen.synth.objects import Movable
from datagen.synth.params import (
    CLASS_NAMES,
    HARD_CASE_FRAMES,
    HARD_CASES,
    MOTION_PARKED,
    SCENARIOS,
    SMALL_MOVER_CASES,
    STEREO_BASELINE_M,
)
from datagen.synth.render import CameraView, finish_image, render_view
from datagen.synth.scene import Scene, build_scene
from datagen.synth.sparse import select_points

#: Image sides must be multiples of this (the network's downsampling).
SIZE_MULTIPLE = 32
MIN_FRAMES = 3
_SEQUENCE_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
#: Random stream of the per-image sensor noise.
_STREAM_NOISE = 5
#: Decimals kept for metres in instances.json.
_JSON_DECIMALS = 4


@dataclass(frozen=True)
class SynthResult:
    """What :func:`synthesize` wrote.

    Attributes:
        out_dir: Output root (KITTI Odometry layout below it).
        sequence: Sequence name.
        frames: Number of frames written.
        size: Image size (H, W) in pixels.
        seed: Scene seed.
        seconds: Wall time of the call.
        moving_instances: Moving objects visible in at least one frame.
        parked_instances: Parked cars and standing pedestrians visible in at
            least one frame.
        hard_cases: Hard case name -> track ids of the visible objects
            placed for it (see docs/synthetic.md).
        scenario: The scenario (``params.SCENARIOS``) the scene was drawn with.
    """

    out_dir: Path
    sequence: str
    frames: int
    size: tuple[int, int]
    seed: int
    seconds: float
    moving_instances: int
    parked_instances: int
    hard_cases: dict[str, tuple[int, ...]]
    scenario: str = "default"


def _validate(out_dir, frames, seed, size, sequence, progress, scenario) -> tuple[Path, tuple[int, int]]:
    if not isinstance(out_dir, (str, os.PathLike)):
        raise ValueError(f"out_dir must be a path, got {out_dir!r}")
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)):
        raise ValueError(f"frames must be an integer, got {frames!r}")
    if frames < MIN_FRAMES:
        raise ValueError(f"frames must be at least {MIN_FRAMES} (a keyframe and two neighbours), got {frames}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    try:
        height, width = size
    except (TypeError, ValueError):
        raise ValueError(f"size must be (height, width), got {size!r}") from None
    for name, side in (("height", height), ("width", width)):
        if isinstance(side, bool) or not isinstance(side, (int, np.integer)):
            raise ValueError(f"size {name} must be an integer, got {side!r}")
        if side < SIZE_MULTIPLE or side % SIZE_MULTIPLE:
            raise ValueError(
                f"size {name} must be a positive multiple of {SIZE_MULTIPLE}, got {side} (size {height}x{width})"
            )
    if not isinstance(sequence, str) or not _SEQUENCE_NAME.match(sequence):
        raise ValueError(f"sequence must be a non-empty name of letters, digits, '_' or '-', got {sequence!r}")
    if progress is not None and not callable(progress):
        raise ValueError(f"progress must be callable or None, got {progress!r}")
    if not isinstance(scenario, str) or scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)}, got {scenario!r}")
    return Path(out_dir), (int(height), int(width))


class _Tally:
    """Per-object, per-frame statistics for instances.json."""

    def __init__(self, n_objects: int, frames: int):
        self.pixels = np.zeros((n_objects, frames), dtype=np.int64)
        self.occluded = np.zeros((n_objects, frames), dtype=np.int64)
        self.min_depth = np.full((n_objects, frames), np.nan)

    def add(self, frame: int, view: CameraView) -> None:
        idx = view.object_index.ravel()
        seen = idx >= 0
        counts = np.bincount(idx[seen], minlength=self.pixels.shape[0])
        self.pixels[:, frame] = counts
        for oi in np.flatnonzero(counts):
            self.min_depth[oi, frame] = float(view.depth.ravel()[idx == oi].min())
        for oi, n in view.occluded_by_moving.items():
            self.occluded[oi, frame] = n


def _write_frame(scene: Scene, paths: writer.SequencePaths, frame: int, tally: _Tally) -> None:
    left = render_view(scene, frame, ground_truth=True)
    right = render_view(scene, frame, right=True)
    name = writer.frame_name(frame, "png")
    sigma = scene.params.noise_sigma
    rgb_left = finish_image(
        left.rgb, scene.exposure[frame], np.random.default_rng([scene.seed, _STREAM_NOISE, frame, 0]), sigma
    )
    rgb_right = finish_image(
        right.rgb, scene.exposure[frame], np.random.default_rng([scene.seed, _STREAM_NOISE, frame, 1]), sigma
    )
    writer.write_png(paths.left / name, rgb_left)
    writer.write_png(paths.right / name, rgb_right)

    objects = scene.objects
    index = left.object_index
    values = np.array([writer.instance_value(o.class_id, o.track_id) for o in objects] + [0], dtype=np.uint16)
    moving = np.array([o.moving for o in objects] + [False])
    depth_png = encode_lidar(left.depth)
    writer.write_png(paths.depth / name, depth_png)
    static = (~moving[index]) & (depth_png > 0)
    points = select_points(rgb_left, static)
    inv_depth = np.where(points, 1.0 / np.maximum(left.depth, 1e-6), 0.0)
    writer.write_png(paths.sparse / name, encode_dvso(inv_depth, scene.intrinsics.fx))
    writer.write_png(paths.instances / name, values[index])
    writer.write_npy(paths.moving / writer.frame_name(frame, "npy"), moving[index])
    tally.add(frame, left)


def _round(x: float) -> float:
    return round(float(x), _JSON_DECIMALS)


def _instance_record(obj: Movable, oi: int, tally: _Tally) -> dict:
    hx, hz = obj.half_footprint()
    height = max(-(b.centre[1] - b.half[1]) for b in obj.boxes)
    min_depth = [None if math.isnan(d) else _round(d) for d in tally.min_depth[oi]]
    return {
        "id": obj.track_id,
        "value": writer.instance_value(obj.class_id, obj.track_id),
        "class": CLASS_NAMES[obj.class_id],
        "class_id": obj.class_id,
        "state": "moving" if obj.moving else "parked",
        "motion": obj.motion,
        "speed": _round(obj.speed),
        "plain": obj.plain,
        "hard_cases": list(obj.roles),
        "size_m": {"width": _round(2 * hx), "height": _round(height), "length": _round(2 * hz)},
        "pixels": [int(n) for n in tally.pixels[oi]],
        "occluded_by_moving": [int(n) for n in tally.occluded[oi]],
        "min_depth_m": min_depth,
    }


def _instances_json(scene: Scene, sequence: str, tally: _Tally, scenario: str) -> dict:
    records = [_instance_record(o, oi, tally) for oi, o in enumerate(scene.objects) if tally.pixels[oi].any()]
    # The default scenario's table keeps its earlier keys (its files are byte-identical to before issue 26).
    names = HARD_CASES if scenario == "default" else HARD_CASES + SMALL_MOVER_CASES
    cases = {case: [r["id"] for r in records if case in r["hard_cases"]] for case in names}
    generator = {"name": "datagen synth", "seed": scene.seed, "hard_case_frames": HARD_CASE_FRAMES}
    if scenario != "default":
        generator["scenario"] = scenario
    return {
        "format": writer.GT_FORMAT,
        "version": writer.GT_VERSION,
        "sequence": sequence,
        "frames": scene.frames,
        "frame_ids": list(range(scene.frames)),
        "image_size": list(scene.size),
        "classes": {str(k): v for k, v in CLASS_NAMES.items()},
        "units": {"speed": "m/frame", "min_depth_m": "m", "pixels": "pixels"},
        "generator": generator,
        "hard_cases": cases,
        "instances": records,
    }


def synthesize(
    out_dir: Path,
    frames: int,
    seed: int,
    size: tuple[int, int] = (256, 512),
    sequence: str = "00",
    progress: Callable[[int, int], None] | None = None,
    scenario: str = "default",
) -> SynthResult:
    """Render a synthetic street sequence in the KITTI Odometry layout.

    Writes left/right images, calib.txt, times.txt, poses, dense and sparse
    depth, instance PNGs, per-frame moving-object masks and instances.json
    under ``out_dir`` (layout in docs/synthetic.md). The same arguments give
    byte-identical files. Frame files of an earlier, longer run of the same
    sequence are removed.

    Args:
        out_dir: Output root.
        frames: Number of frames (>= 3). From ``HARD_CASE_FRAMES`` (10)
            frames on, every hard case is present.
        seed: Non-negative scene seed.
        size: Image (height, width) in pixels, multiples of 32.
        sequence: Sequence name (folder name).
        progress: Called as ``progress(done, total)`` after each frame.
        scenario: ``default``, or ``small-movers``: the same street and hard
            cases plus the small-mover cases of docs/synthetic.md (far
            oncoming cars, crossing pedestrians, parked objects beside them),
            present in every frame.

    Returns:
        A summary of what was written.

    Raises:
        ValueError: On invalid arguments.
    """
    out, size = _validate(out_dir, frames, seed, size, sequence, progress, scenario)
    start = time.perf_counter()
    frames, seed = int(frames), int(seed)
    scene = build_scene(seed, frames, size, SCENARIOS[scenario])
    paths = writer.SequencePaths(out, sequence)
    writer.remove_stale(paths, frames)
    write_text_atomic(paths.calib, format_calib(scene.intrinsics, STEREO_BASELINE_M))
    write_text_atomic(paths.times, format_times(frames))
    write_text_atomic(paths.poses, format_poses(scene.poses))
    tally = _Tally(len(scene.objects), frames)
    for frame in range(frames):
        _write_frame(scene, paths, frame, tally)
        if progress is not None:
            progress(frame + 1, frames)
    table = _instances_json(scene, sequence, tally, scenario)
    writer.write_json(paths.instances_json, table)
    states = [r["state"] for r in table["instances"]]
    return SynthResult(
        out_dir=out,
        sequence=sequence,
        frames=frames,
        size=size,
        seed=seed,
        seconds=time.perf_counter() - start,
        moving_instances=states.count("moving"),
        parked_instances=states.count(MOTION_PARKED),
        hard_cases={k: tuple(v) for k, v in table["hard_cases"].items()},
        scenario=scenario,
    )
