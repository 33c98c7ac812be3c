"""D_t^S of a ``build-masks`` run's keyframes: from its stage cache, or computed (and cached) when missing.

The cache is found with the engine's own key computation: the depth stage's
spec of :func:`datagen.masks.pipeline.mask_specs` for the run's config, put
through :func:`workflows.graph.build_graph` for the requested frames, gives
each frame's cache file exactly as ``build-masks`` does (its config
sections, the dataset path, the state of the files it reads). A frame whose
file is there is loaded; one whose file is missing (another config, an
edited dataset, a cleared cache) is computed with the same stage function
and saved into the cache under the run's work-directory lock, so a later
``build-masks`` finds it.
"""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from datagen.config import PipelineConfig
from datagen.masks.pipeline import mask_specs
from datagen.masks.stage_results import load_depth
from datagen.run_resources import run_context
from datagen.stages.types import DepthMaps
from workflows import (
    CACHED,
    DEFAULT_WORK_DIR,
    FAILED,
    PENDING,
    CorruptCacheEntry,
    RunPlan,
    SequencePlan,
    StageSpec,
    Task,
    TaskCall,
    build_graph,
    execute_task,
    files_fingerprint,
    remove_entry,
    verify_entry,
    work_dir_lock,
)

DEPTH_STAGE = "depth"


class StaticDepthError(RuntimeError):
    """D_t^S of a frame could not be computed (the message names the frame and the error)."""


def work_dir_of(config: PipelineConfig, out: Path) -> Path:
    """The run's stage cache: ``workflow.work_dir``, or ``OUT/.work`` (as ``build-masks``)."""
    return Path(config.workflow.work_dir) if config.workflow.work_dir is not None else Path(out) / DEFAULT_WORK_DIR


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
        self.context = run_context(dataset, [reader.name], config, out, device)
        self.work_dir = work_dir_of(config, out)
        self.spec: StageSpec = next(s for s in mask_specs(config) if s.name == DEPTH_STAGE)
        plan = RunPlan((SequencePlan(reader.name, tuple(frames), tuple(reader.frame_ids)),), config.data.dilation)
        graph = build_graph([self.spec], plan, config, self.context.dataset_id, self.work_dir, (), self._sources)
        self.sequence = reader.name
        self.tasks: dict[int, Task] = {t.id.frame: t for t in graph}
        self.counts = DepthCounts()
        for frame, task in self.tasks.items():
            if task.state == CACHED:
                self.tasks[frame] = self._unless_corrupt(task)

    @staticmethod
    def _unless_corrupt(task: Task) -> Task:
        # As the engine does: a truncated or damaged entry counts as missing and is computed again.
        try:
            verify_entry(task.path)
        except CorruptCacheEntry:
            remove_entry(task.path)
            return dataclasses.replace(task, state=PENDING)
        return task

    def _sources(self, spec: StageSpec, sequence: str, frame: int) -> str:
        # The fingerprint the engine puts into frame-stage keys (workflows.engine.run_stages).
        return files_fingerprint(spec.source_files(self.context, sequence, frame))

    @property
    def missing(self) -> int:
        """Frames whose D_t^S is not in the cache (to be computed)."""
        return sum(t.state == PENDING for t in self.tasks.values())

    @contextlib.contextmanager
    def session(self) -> Iterator["StaticDepth"]:
        """Hold the work directory's lock while frames are computed into it (nothing to hold when all are cached)."""
        if not self.missing:
            yield self
            return
        with work_dir_lock(self.work_dir):
            yield self

    def path(self, frame_id: int) -> Path:
        """The cache file of a frame's depth result."""
        return self.tasks[frame_id].path

    def __call__(self, frame_id: int) -> DepthMaps:
        """The depth maps of ``frame_id`` (D_t^S: ``static``, ``static_valid``).

        Raises:
            StaticDepthError: the frame is not planned, or computing it failed.
        """
        task = self.tasks.get(frame_id)
        if task is None:
            raise StaticDepthError(f"sequence {self.sequence}, frame {frame_id}: no depth task (not planned)")
        if task.state == CACHED and task.path.is_file():
            self.counts.cached += 1
            return load_depth(task.path)
        outcome = execute_task(self.context, TaskCall.of(task), {DEPTH_STAGE: self.spec}, 0)
        if outcome.status == FAILED or outcome.path is None:
            why = f"{outcome.error.type}: {outcome.error.message}" if outcome.error else outcome.reason
            raise StaticDepthError(f"sequence {self.sequence}, frame {frame_id}: computing D_t^S failed: {why}")
        self.counts.computed += outcome.status != CACHED
        return load_depth(Path(outcome.path))
