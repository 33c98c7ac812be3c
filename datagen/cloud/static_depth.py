"""D_t^S of a ``build-masks`` run's keyframes: from its stage cache, or computed (and cached) when missing.

The engine's :class:`workflows.StageResults` does the work: given the
pipeline's stages (:func:`datagen.masks.pipeline.mask_specs` for the run's
config) and the requested frames, it finds each frame's depth result in the
run's cache with the keys ``build-masks`` uses (its config sections, the
dataset path, the state of the files it reads), checks it against its
checksum, and computes a missing or corrupt one with the same stage function,
saving it into the cache under the work-directory lock, so a later
``build-masks`` finds it. This module only names the stage and the sequence.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from datagen.config import PipelineConfig
from datagen.masks.pipeline import mask_specs
from datagen.run_resources import run_context
from datagen.stages.types import DepthMaps
from workflows import RunPlan, SequencePlan, StageResults, TaskFailed

DEPTH_STAGE = "depth"


class StaticDepthError(RuntimeError):
    """D_t^S of a frame could not be computed (the message names the frame and the error)."""


@dataclass
class DepthCounts:
    """How the frames' depth was found: ``cached`` loaded, ``computed`` recomputed (and cached)."""

    cached: int = 0
    computed: int = 0


class StaticDepth:
    """D_t^S of the frames of one sequence of a ``build-masks`` run.

    Args:
        dataset: the dataset root the run read.
        reader: the sequence's reader (its ``frame_ids`` are the frames available).
        frames: the keyframes wanted.
        config: the run's config (as recorded in OUT).
        out: the run's output folder.
        device: where a recomputation runs.
    """

    def __init__(
        self, dataset: Path, reader: Any, frames: tuple[int, ...], config: PipelineConfig, out: Path, device: str
    ):
        self.sequence = reader.name
        self.frames = tuple(frames)
        context = run_context(dataset, [reader.name], config, out, device)
        plan = RunPlan((SequencePlan(reader.name, self.frames, tuple(reader.frame_ids)),), config.data.dilation)
        self.results = StageResults(mask_specs(config), DEPTH_STAGE, plan, context, config.workflow.work_dir)
        self.work_dir = self.results.work_dir  # the run's stage cache

    @property
    def missing(self) -> int:
        """Frames whose D_t^S is not in the cache (to be computed)."""
        return self.results.missing

    @property
    def counts(self) -> DepthCounts:
        """Frames served so far: loaded from the cache, computed."""
        return DepthCounts(self.results.loaded, self.results.computed)

    @contextlib.contextmanager
    def session(self) -> Iterator["StaticDepth"]:
        """Hold the work directory's lock while frames are computed into it (nothing to hold when all are cached)."""
        with self.results.session():
            yield self

    def path(self, frame_id: int) -> Path:
        """The cache file of a frame's depth result."""
        return self.results.path(self.sequence, frame_id)

    def __call__(self, frame_id: int) -> DepthMaps:
        """The depth maps of ``frame_id`` (D_t^S: ``static``, ``static_valid``).

        Raises:
            StaticDepthError: the frame is not planned, or computing it failed.
        """
        if frame_id not in self.frames:
            raise StaticDepthError(f"sequence {self.sequence}, frame {frame_id}: no depth task (not planned)")
        try:
            return self.results.get(self.sequence, frame_id)
        except TaskFailed as exc:
            raise StaticDepthError(
                f"sequence {self.sequence}, frame {frame_id}: computing D_t^S failed: {exc.why}"
            ) from None
