"""The ``build-masks`` pipeline as stage declarations: instances, depth, moving, match, export, index.

Each stage is a :class:`~workflows.stage.StageSpec` whose ``compute`` reads
what it needs through the run context's reader (the I/O edge) and calls the
pure stage function of :mod:`datagen.stages`:

| stage | scope | inputs | result |
|---|---|---|---|
| instances | frame | keyframe image (or instance PNG) | :class:`Instances` |
| depth | frame | keyframe, temporal frames, stereo frame | :class:`DepthMaps` |
| moving | frame | images (*), depth of t (**), instances (***) | :class:`MovingEvidence` |
| links | frame | instances and moving of t, instances of t+1 | :class:`FrameLinks` |
| tracks | chunk | links of the chunk's frames and t-k .. t+k | records per keyframe |
| match | frame | tracks (the chunk of t), instances of t | :class:`FrameDecision` |
| export | frame | match of t (****) | mvobj_mask/<t>.npy, aux/<t>.json, .png (mvobj_ignore/<t>.npy) |
| index | sequence | export of every frame | index_mask.json |

(*) also t-k .. t+k for ``moving.far_frames`` (:mod:`datagen.masks.far_frames`);
(**) and of t' for ``moving.occlusion``; (***) of t, and of t' too for
``moving.silhouette``; (****) with the instances of t for ``export.ignore_mask``,
and instances, depth, moving of t for previews. k of the match is
``match.track_frames``.

The two output stages are :mod:`datagen.masks.export`.

**Neighbours**: the temporal frames of t are ``reader.temporal_ids`` (t-1 and
t+1 for ``data.frame_count: 2``, offsets times ``data.dilation``) that exist.
One is enough; a frame with none is skipped before the run, with the reason
(:func:`plan_frames`). Matching uses t -/+ ``data.dilation`` where present
(to t -/+ k times it for ``match.track_frames: k``, frames outside
``--frames`` included).
Neighbour inputs are optional: where a neighbour's stage failed, the frame
is matched (or its occlusion checked) without it, as at a sequence end, and
that result is not cached (``StageInput.optional``), so the next run redoes
it with the neighbour.

**Cache keys** follow the dataset's files: each frame stage names the files it
reads (``source_files``: the images :func:`read_views` reads plus poses and
calibration for depth and moving; the instance PNG, or the keyframe for Mask
R-CNN, for instances). Match reads no file, and the export's images are
those its depth inputs already name. The export's key covers every config
section, since its aux files carry the hash of the whole config. The stages that use torch or OpenCV run
with ``workflow.threads`` CPU threads (:mod:`datagen.threads`), in-process
and on dask workers alike, so both give the same bytes.

How each stage's result is saved to and loaded from the cache is
:mod:`datagen.masks.stage_results`.

Everything referenced by the specs is a module-level function (or a
``functools.partial`` of one), so the specs travel to dask workers by reference.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from datagen.config import PipelineConfig
from datagen.masks.export import EXPORT_STAGE, INDEX_STAGE, compute_export, compute_index
from datagen.masks.far_frames import far_files, far_ids, read_far_views
from datagen.masks.match_stages import LINKS_STAGE, TRACKS_STAGE, links_spec, match_spec, tracks_spec
from datagen.masks.stage_results import (
    load_depth,
    load_instances,
    load_json,
    load_moving,
    save_depth,
    save_instances,
    save_json,
    save_moving,
)
from datagen.out.summary import FrameProblem
from datagen.run_resources import sequence_reader
from datagen.stages.types import DepthMaps, Instances, MovingEvidence
from datagen.threads import fixed_threads, run_threads
from monorec import frame_offsets
from workflows import SEQUENCE_SCOPE, StageInput, StageSpec

STAGES = ("instances", "depth", "moving", LINKS_STAGE, TRACKS_STAGE, "match", EXPORT_STAGE, INDEX_STAGE)

NEIGHBOUR_STAGE = "neighbours"  # the "stage" named in a skip for lack of temporal frames
STAGE_VERSION = "1"
# 2: the classical backend computes its sweep with OpenCV (datagen/stages/plane_sweep.py): other depths than 1.
DEPTH_STAGE_VERSION = "2"
INSTANCES_STAGE_VERSION = "2"  # 2: the cache file holds the masks' bits packed (datagen/masks/stage_results.py)
EXPORT_VERSION = "2"  # 2: one export task per frame, results list the files written


# ------------------------------------------------------------- neighbours


def neighbour_ids(reader: Any, frame_id: int, config: PipelineConfig) -> list[int]:
    """The temporal frames of ``frame_id`` that exist in the sequence."""
    return reader.temporal_ids(frame_id, config.data.frame_count, config.data.dilation)


def plan_frames(
    readers: Sequence[Any], config: PipelineConfig, frame_range: Optional[tuple[int, int]] = None
) -> tuple[dict[str, tuple[int, ...]], list[FrameProblem]]:
    """The frames to process per sequence, and those skipped for lack of temporal frames.

    Args:
        readers: the sequences' readers.
        config: the run's config (``data.frame_count``, ``data.dilation``).
        frame_range: (first, last) frame ids, both included, or None for all.

    Returns:
        sequence -> frame ids to process; the skipped frames with the reason.
    """
    frames: dict[str, tuple[int, ...]] = {}
    skipped: list[FrameProblem] = []
    for reader in readers:
        keep = []
        for frame_id in reader.frame_ids:
            if frame_range is not None and not frame_range[0] <= frame_id <= frame_range[1]:
                continue
            if neighbour_ids(reader, frame_id, config):
                keep.append(frame_id)
                continue
            wanted = [frame_id + o * config.data.dilation for o in tuple(frame_offsets(config.data.frame_count))]
            skipped.append(
                FrameProblem(
                    reader.name,
                    frame_id,
                    NEIGHBOUR_STAGE,
                    f"no temporal frame: none of frames {', '.join(map(str, wanted))} exists",
                )
            )
        frames[reader.name] = tuple(keep)
    return frames, skipped


def match_neighbours(config: PipelineConfig) -> tuple[int, ...]:
    """The match stage's neighbour offsets (times the dilation): t-1, t+1, or t-k .. t+k for ``match.track_frames``."""
    return tuple(sorted(s * o for o in range(1, config.match.track_frames + 1) for s in (-1, 1)))


def frames_used(reader: Any, frames: Sequence[int], config: PipelineConfig) -> list[int]:
    """Every frame the run reads for ``frames``: themselves, temporal frames and match neighbours."""
    used = set(frames)
    available = set(reader.frame_ids)
    for f in frames:
        used.update(neighbour_ids(reader, f, config))
        used.update(far_ids(reader, f, config))
        used.update(f + o * config.data.dilation for o in match_neighbours(config))
    used &= available
    return sorted(used)


# ------------------------------------------------------------ reading edge


def read_views(reader: Any, frame_id: int, config: PipelineConfig) -> Any:
    """The keyframe, its temporal frames and its stereo frame (a ``KeyframeViews``), read at the target size.

    Raises:
        DatasetError: an image fails to decode (the message names it).
        ValueError: the frame has no temporal frame or no stereo image.
    """
    from datagen.stages.views import KeyframeViews  # torch: imported where a stage runs, not by the command

    ids = neighbour_ids(reader, frame_id, config)
    if not ids:
        raise ValueError(f"frame {frame_id} has no temporal frame")
    if not reader.is_stereo:
        raise ValueError(f"sequence {reader.name} has no stereo frames")
    return KeyframeViews(
        frame_id=frame_id,
        keyframe=reader.read_image(frame_id),
        pose=reader.pose(frame_id),
        intrinsics=reader.intrinsics.copy(),
        stereo=reader.read_image(frame_id, right=True),
        stereo_transform=reader.stereo_transform.copy(),
        frame_ids=tuple(ids),
        frames=tuple(reader.read_image(i) for i in ids),
        frame_poses=tuple(reader.pose(i) for i in ids),
    )


def view_files(ctx: Any, sequence: str, frame_id: int) -> list[Path]:
    """The files :func:`read_views` reads for ``frame_id``, with the poses and calibration."""
    reader = sequence_reader(ctx, sequence)
    files = [reader.image_path(i) for i in (frame_id, *neighbour_ids(reader, frame_id, ctx.config))]
    if reader.is_stereo:
        files.append(reader.image_path(frame_id, right=True))
    return [*files, *reader.source.metadata_files]


def moving_files(ctx: Any, sequence: str, frame_id: int) -> list[Path]:
    """The files the moving stage reads: :func:`view_files` and, for ``moving.far_frames``, the far images."""
    return [*view_files(ctx, sequence, frame_id), *far_files(ctx, sequence, frame_id)]


def instance_files(ctx: Any, sequence: str, frame_id: int) -> list[Path]:
    """The file the instances stage reads: the instance PNG, or the keyframe for Mask R-CNN."""
    cfg = ctx.config
    reader = sequence_reader(ctx, sequence)
    if cfg.instances.backend == "files":
        from datagen.stages.instances_files import FileInstances

        return [FileInstances.from_reader(reader, cfg.instances).path(frame_id)]
    return [reader.image_path(frame_id)]


# ------------------------------------------------------------------ models


def perceptual_model(ctx: Any) -> Any:
    """The run's perceptual error, built once per process."""
    from datagen.stages.perceptual import build_perceptual

    cfg = ctx.config
    factory = functools.partial(
        build_perceptual,
        cfg.perceptual,
        ctx.device,
        random_weights=cfg.perceptual.vgg16.random_weights,
        seed=cfg.runtime.seed,
    )
    return ctx.model("perceptual", factory, cfg.perceptual, cfg.runtime.seed)


def maskrcnn_model(ctx: Any) -> Any:
    """The run's Mask R-CNN, built once per process."""
    from datagen.stages.instances_maskrcnn import MaskRCNNInstances

    cfg = ctx.config
    factory = functools.partial(
        MaskRCNNInstances.from_config,
        cfg.instances,
        ctx.device,
        random_weights=cfg.instances.maskrcnn.random_weights,
        seed=cfg.runtime.seed,
    )
    return ctx.model("maskrcnn", factory, cfg.instances, cfg.runtime.seed)


def depth_model(ctx: Any) -> Any:
    """The run's MonoRec depth model, built once per process."""
    from datagen.stages.depth_monorec import load_depth_model

    cfg = ctx.config
    return ctx.model(
        "monorec-depth", functools.partial(load_depth_model, cfg.depth.monorec, ctx.device), cfg.depth.monorec
    )


# ------------------------------------------------------------------ stages


def compute_instances(ctx: Any, sequence: str, frame_id: int, inputs: Mapping) -> Instances:
    """Instances of the keyframe (files or Mask R-CNN backend).

    Only Mask R-CNN runs with ``workflow.threads``: the files backend is
    numpy and PIL, whose results no thread count changes, and setting the
    count would import torch (seconds) in a task that needs none.
    """
    cfg = ctx.config
    reader = sequence_reader(ctx, sequence)
    if cfg.instances.backend == "files":
        from datagen.stages.instances_files import FileInstances

        return FileInstances.from_reader(reader, cfg.instances)(frame_id)
    if cfg.instances.backend == "maskrcnn":
        with fixed_threads(cfg.workflow.threads):
            return maskrcnn_model(ctx)([reader.read_image(frame_id)])[0]
    raise ValueError(f"unknown instances.backend {cfg.instances.backend!r}")


def compute_depth(ctx: Any, sequence: str, frame_id: int, inputs: Mapping) -> DepthMaps:
    """D_t and D_t^S of the keyframe (classical or monorec backend), with ``workflow.threads``.

    The classical backend is OpenCV and numpy: only OpenCV's thread count is
    set, so that a worker's first depth task does not import torch.
    """
    cfg = ctx.config
    views = read_views(sequence_reader(ctx, sequence), frame_id, cfg)
    if cfg.depth.backend == "classical":
        from datagen.stages.depth_classical import classical_depth

        with fixed_threads(cfg.workflow.threads, with_torch=False):
            return classical_depth(views, cfg.cost_volume, cfg.depth.classical, ctx.device)
    if cfg.depth.backend == "monorec":
        from datagen.stages.depth_monorec import monorec_depth

        with fixed_threads(cfg.workflow.threads):
            return monorec_depth(views, depth_model(ctx))
    raise ValueError(f"unknown depth.backend {cfg.depth.backend!r}")


@run_threads
def compute_moving(ctx: Any, sequence: str, frame_id: int, inputs: Mapping) -> MovingEvidence:
    """The three criteria and the moving-pixel map of the keyframe."""
    from datagen.stages.moving import moving_evidence

    cfg = ctx.config
    reader = sequence_reader(ctx, sequence)
    views = read_views(reader, frame_id, cfg)
    neighbours = {f: inputs[("depth", f)] for s, f in inputs if s == "depth" and f != frame_id}
    instances = inputs[("instances", frame_id)] if ("instances", frame_id) in inputs else None
    others = {f: inputs[("instances", f)] for s, f in inputs if s == "instances" and f != frame_id}
    far = read_far_views(reader, frame_id, cfg) if cfg.moving.far_frames else None
    return moving_evidence(
        views,
        inputs[("depth", frame_id)],
        perceptual_model(ctx),
        cfg.moving,
        neighbours,
        instances,
        others,
        far,
        tuple(cfg.cost_volume.inv_depth_min_max),
    )


# ------------------------------------------------------------------- specs


def mask_specs(config: PipelineConfig) -> list[StageSpec]:
    """The six stages of ``build-masks`` for this config.

    The moving stage consumes the depth of the temporal frames only when
    ``moving.occlusion`` needs it, and their instances only for
    ``moving.silhouette`` (its own instances for instance pooling and
    ``moving.far_frames``); match consumes instances and moving of t-k .. t+k
    for ``match.track_frames: k``; export consumes instances, depth and
    moving only when it writes previews (instances alone for
    ``export.ignore_mask``). Index consumes the export of every frame; a
    frame whose export failed is left out of ``index_mask.json``.
    """
    return [
        _instances_spec(),
        _depth_spec(),
        _moving_spec(config),
        links_spec(),
        tracks_spec(config),
        match_spec(),
        _export_spec(config),
        _index_spec(),
    ]


def _instances_spec() -> StageSpec:
    return StageSpec(
        "instances",
        (),
        ("data", "instances", "runtime.seed", "workflow.threads"),
        compute_instances,
        save_instances,
        load_instances,
        version=INSTANCES_STAGE_VERSION,
        source_files=instance_files,
    )


def _depth_spec() -> StageSpec:
    return StageSpec(
        "depth",
        (),
        ("data", "cost_volume", "depth", "workflow.threads"),
        compute_depth,
        save_depth,
        load_depth,
        version=DEPTH_STAGE_VERSION,
        source_files=view_files,
    )


def _moving_spec(config: PipelineConfig) -> StageSpec:
    offsets = tuple(frame_offsets(config.data.frame_count))
    inputs = [StageInput("depth")]
    if config.moving.occlusion != "none":
        inputs.append(StageInput("depth", offsets, optional=True))
    if config.moving.pooling == "instance" or config.moving.far_frames:
        inputs.append(StageInput("instances"))
    if config.moving.silhouette:
        inputs.append(StageInput("instances", offsets, optional=True))
    return StageSpec(
        "moving",
        tuple(inputs),
        ("data", "perceptual", "moving", "cost_volume.inv_depth_min_max", "runtime.seed", "workflow.threads"),
        compute_moving,
        save_moving,
        load_moving,
        version=STAGE_VERSION,
        source_files=moving_files,
    )


def _export_spec(config: PipelineConfig) -> StageSpec:
    inputs = [StageInput("match")]
    if config.export.previews:
        inputs += [StageInput(s) for s in ("instances", "depth", "moving")]
    elif config.export.ignore_mask:
        inputs.append(StageInput("instances"))
    return StageSpec(
        EXPORT_STAGE,
        tuple(inputs),
        tuple(f.name for f in dataclasses.fields(PipelineConfig)),  # aux files carry the whole config's hash
        compute_export,
        save_json,
        load_json,
        suffix=".json",
        version=EXPORT_VERSION,
    )


def _index_spec() -> StageSpec:
    return StageSpec(
        INDEX_STAGE,
        (StageInput(EXPORT_STAGE, optional=True),),
        (),
        compute_index,
        save_json,
        load_json,
        suffix=".json",
        scope=SEQUENCE_SCOPE,
        version=EXPORT_VERSION,
    )
