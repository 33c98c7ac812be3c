"""The run report (``OUT/run-report.json``) and the cache manifest (``WORK/manifest.json``)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Optional

from base import write_json_atomic
from workflows.cache import MANIFEST_NAME
from workflows.status import CACHED, CANCELLED, COMPUTED, FAILED, SKIPPED
from workflows.task_runner import Outcome

REPORT_NAME = "run-report.json"
REPORT_SCHEMA_VERSION = 1
OK, FAILED_RUN, INTERRUPTED = "ok", "failed", "interrupted"
EXIT_CODES = {OK: 0, FAILED_RUN: 1, INTERRUPTED: 130}


@dataclass
class StageStats:
    """Counts and times of one stage.

    Attributes:
        tasks: tasks of the stage in this run's graph.
        computed, cached, failed, skipped, cancelled: by outcome.
        task_s: summed seconds of the computed tasks (work done).
        wall_s: first start to last end of the computed tasks (elapsed).
    """

    tasks: int = 0
    computed: int = 0
    cached: int = 0
    failed: int = 0
    skipped: int = 0
    cancelled: int = 0
    task_s: float = 0.0
    wall_s: float = 0.0

    def done(self) -> int:
        """Tasks finished so far, whatever their outcome."""
        return self.computed + self.cached + self.failed + self.skipped + self.cancelled


def stage_stats(
    stages: Iterable[str], outcomes: Iterable[Outcome], totals: Optional[Mapping[str, int]] = None
) -> dict[str, StageStats]:
    """Per-stage statistics of ``outcomes`` (stages in the given order).

    Args:
        stages: stage names, in display order.
        outcomes: the outcomes known (all of them, unless the run was interrupted).
        totals: tasks per stage in the graph; by default the outcomes' count.
    """
    stats = {name: StageStats(tasks=(totals or {}).get(name, 0)) for name in stages}
    spans: dict[str, list[float]] = {}
    for o in outcomes:
        s = stats.setdefault(o.id.stage, StageStats())
        if totals is None:
            s.tasks += 1
        setattr(s, o.status, getattr(s, o.status) + 1)
        if o.status in (COMPUTED, FAILED) and o.finished:
            s.task_s += o.seconds
            span = spans.setdefault(o.id.stage, [o.started, o.finished])
            span[0], span[1] = min(span[0], o.started), max(span[1], o.finished)
    for name, (first, last) in spans.items():
        stats[name].wall_s = last - first
    return stats


@dataclass
class RunReport:
    """What a run did.

    Attributes:
        status: ``ok``, ``failed`` (some task failed) or ``interrupted``.
        stages: statistics per stage, in stage order.
        outcomes: every task's outcome.
        cluster: where it ran; dashboard: its address, if any.
        started, finished: wall-clock seconds.
        setup_s: seconds before the first task was handed out (graph, cluster start).
        frames: frames planned.
        removed_temp_files: leftovers of killed writers removed at start.
        rerun: cached tasks run again because the command's check found
            what they wrote outside the cache missing or different
            (``{sequence, frame, stage, reason}``).
        repaired: corrupt cache entries (bytes not matching their checksum)
            that were deleted and recomputed (``{sequence, frame, stage, reason}``).
    """

    status: str
    stages: dict[str, StageStats]
    outcomes: list[Outcome] = field(default_factory=list)
    cluster: str = ""
    dashboard: Optional[str] = None
    started: float = 0.0
    finished: float = 0.0
    frames: int = 0
    removed_temp_files: int = 0
    setup_s: float = 0.0
    rerun: list[dict] = field(default_factory=list)
    repaired: list[dict] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        """The process exit code of the run's status."""
        return EXIT_CODES[self.status]

    @property
    def wall_s(self) -> float:
        """Seconds from start to finish."""
        return self.finished - self.started

    @property
    def frames_per_s(self) -> float:
        """Planned frames over the time after setup (0 when nothing ran)."""
        run_s = self.wall_s - self.setup_s
        return self.frames / run_s if run_s > 0 else 0.0

    def with_status(self, status: str) -> list[Outcome]:
        """The outcomes with this status."""
        return [o for o in self.outcomes if o.status == status]

    @property
    def failed(self) -> list[Outcome]:
        """The tasks that failed (after their retries), in run order."""
        return self.with_status(FAILED)

    @property
    def skipped(self) -> list[Outcome]:
        """The tasks skipped (a required input missing or not made), in run order."""
        return self.with_status(SKIPPED)

    def to_json(self) -> dict:
        """The report as the versioned JSON document (status, times, stage statistics, failures)."""
        return {
            "schema_version": REPORT_SCHEMA_VERSION,
            "status": self.status,
            "exit_code": self.exit_code,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(self.started)),
            "wall_s": round(self.wall_s, 3),
            "setup_s": round(self.setup_s, 3),
            "frames_per_s": round(self.frames_per_s, 3),
            "cluster": self.cluster,
            "dashboard": self.dashboard,
            "frames": self.frames,
            "removed_temp_files": self.removed_temp_files,
            "stages": {
                name: {**vars(s), "task_s": round(s.task_s, 3), "wall_s": round(s.wall_s, 3)}
                for name, s in self.stages.items()
            },
            "failures": [
                {
                    "sequence": o.id.sequence,
                    "frame": o.id.frame,
                    "stage": o.id.stage,
                    "exception": o.error.type if o.error else None,
                    "message": o.error.message if o.error else o.reason,
                    "traceback": o.error.traceback if o.error else None,
                    "attempts": o.attempts,
                    "worker": o.worker,
                }
                for o in self.failed
            ],
            "skipped": [
                {"sequence": o.id.sequence, "frame": o.id.frame, "stage": o.id.stage, "reason": o.reason}
                for o in self.skipped
            ],
            "partial": [
                {"sequence": o.id.sequence, "frame": o.id.frame, "stage": o.id.stage}
                for o in self.outcomes
                if o.partial
            ],
            "cancelled": len(self.with_status(CANCELLED)),
            "rerun": list(self.rerun),
            "repaired": list(self.repaired),
        }

    def write(self, path: Path) -> Path:
        """Write the report atomically (an OSError names the file)."""
        return write_json_atomic(Path(path), self.to_json())


def write_manifest(work_dir: Path, keys: dict, outcomes: Iterable[Outcome], started: float) -> Path:
    """Record, per task of this run, its cache key and what happened to it.

    Args:
        work_dir: the cache folder.
        keys: task id -> cache key.

    Each task gets ``stage, sequence, frame, key, status`` (computed, cached,
    failed, skipped, cancelled), ``partial`` (computed without a failed
    optional input: not cached) and ``path`` (the cached result, relative to
    ``work_dir``; null when there is none).
        outcomes: the run's outcomes.
        started: run start (wall clock).
    """
    work_dir = Path(work_dir)
    tasks = []
    for o in outcomes:
        path = None if o.partial else o.path  # a partial result is deleted at the end of its run
        if path and Path(path).is_relative_to(work_dir):
            path = Path(path).relative_to(work_dir).as_posix()
        tasks.append(
            {
                "stage": o.id.stage,
                "sequence": o.id.sequence,
                "frame": o.id.frame,
                "key": keys.get(o.id),
                "status": o.status,
                "partial": o.partial,
                "path": path,
            }
        )
    doc = {
        "run_started": started,
        "computed": sum(t["status"] == COMPUTED for t in tasks),
        "cached": sum(t["status"] == CACHED for t in tasks),
        "tasks": tasks,
    }
    return write_json_atomic(work_dir / MANIFEST_NAME, doc)


def run_status(outcomes: Iterable[Outcome], interrupted: bool = False) -> str:
    """``ok`` when nothing failed or was cancelled, else ``failed``.

    Skips alone do not fail a run: a frame without the neighbours a stage
    requires is an expected condition (reported with its reason), and a
    skip caused by a failure comes with that failure.
    """
    if interrupted:
        return INTERRUPTED
    bad = any(o.status in (FAILED, CANCELLED) for o in outcomes)
    return FAILED_RUN if bad else OK
