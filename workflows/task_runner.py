"""Running one task where it lands: inputs from the cache, retries, atomic save.

:func:`execute_task` is the function every executor calls, on a dask worker
or in-process. It never raises for a stage's own error: after the configured
retries it returns an :class:`Outcome` that records the failure, so that
dependents that require the result are skipped with a reason, those for
which it is an optional input go on without it (a partial result, never
cached), and the run report gets the traceback. (dask's own ``retries=`` would instead turn every dependent into
the same error.) Lost workers are dask's business: it reschedules their tasks.

Results travel between tasks through the cache files, never through dask's
memory: a task's outcome is a few hundred bytes, workers hold no stage
results between tasks, and a lost worker loses nothing that was finished.

Every result is saved with its checksum (:func:`workflows.cache.write_checksum`,
before the rename into place) and every input is checked against it when a
task reads it (:func:`workflows.cache.load_verified`). A corrupt input fails
the task at once, without retries, with :attr:`Outcome.corrupt` naming the
file: the engine then deletes the entry and recomputes it
(:func:`workflows.engine.run_stages`).
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Optional

from base import atomic_path, sha256_file
from workflows.cache import CorruptCacheEntry, is_cached, load_verified, partial_path, read_checksum, write_checksum
from workflows.graph import Dep, Task, TaskId
from workflows.stage import CHUNK_SCOPE, SEQUENCE_SCOPE, StageSpec
from workflows.status import CACHED, CANCELLED, COMPUTED, FAILED, OK_STATES, SKIPPED


@dataclass(frozen=True)
class ErrorInfo:
    """An exception, as text that survives pickling and JSON."""

    type: str
    message: str
    traceback: str

    @staticmethod
    def from_exception(exc: BaseException, tb: Optional[str] = None) -> "ErrorInfo":
        """The exception's type, message and traceback (``tb`` if given, else formatted from ``exc``)."""
        text = tb if tb is not None else "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        return ErrorInfo(type(exc).__name__, str(exc), text)


@dataclass(frozen=True)
class Outcome:
    """What became of one task.

    Attributes:
        id: the task.
        status: computed, cached, failed, skipped or cancelled.
        path: the result file (None when no result was stored).
        started, finished: wall-clock seconds (``time.time()``) of the work.
        attempts: compute attempts made (0 when nothing was computed).
        worker: ``host:pid`` of the process that ran it.
        error: the last attempt's exception, for failures.
        reason: why it was skipped or cancelled.
        partial: the task ran without an optional input that failed or was
            skipped, or with an input that was itself partial. Its result
            is at ``path`` (:func:`workflows.cache.partial_path`) for the
            rest of this run only; it is not cached, so a later run redoes it.
        checksum: SHA-256 of the result file, when the task saved or found it
            (consumers check their inputs against it); None for results
            known at build time (their checksum file is read instead).
        corrupt: for a failure caused by corrupt inputs, the cache files at fault.
        partial_frames: of a partial per-chunk task, the frames whose own
            inputs fell short (its consumers of other frames are complete).
    """

    id: TaskId
    status: str
    path: Optional[str] = None
    started: float = 0.0
    finished: float = 0.0
    attempts: int = 0
    worker: str = ""
    error: Optional[ErrorInfo] = None
    reason: Optional[str] = None
    partial: bool = False
    checksum: Optional[str] = None
    corrupt: tuple[str, ...] = ()
    partial_frames: tuple[int, ...] = ()

    @property
    def ok(self) -> bool:
        """Whether the task has a usable result."""
        return self.status in OK_STATES

    @property
    def computed(self) -> bool:
        """Whether the task ran in this run and saved its result (rather than finding it cached)."""
        return self.status == COMPUTED

    @property
    def cancelled(self) -> bool:
        """Whether the run stopped before the task ran (``--fail-fast``, an interrupt)."""
        return self.status == CANCELLED

    @property
    def problem(self) -> str:
        """What went wrong, in one line: ``Type: message`` of the error, else the reason ("" when none)."""
        if self.error is not None:
            return f"{self.error.type}: {self.error.message}"
        return self.reason or ""

    @property
    def seconds(self) -> float:
        """Seconds of work (0 when it never ran)."""
        return max(self.finished - self.started, 0.0)

    def read_result(self, load: Callable[[Path], Any]) -> Any:
        """The task's result, ``load(path)`` once its bytes match its checksum.

        Returns:
            The result; None when the task has none (it failed, was skipped
            or cancelled) or its file no longer matches its checksum.
        """
        if not (self.ok and self.path):
            return None
        try:
            return load_verified(Path(self.path), load, self.checksum)
        except CorruptCacheEntry:
            return None


@dataclass(frozen=True)
class TaskCall:
    """What a worker needs to run a task (small: sent with every task)."""

    id: TaskId
    path: str
    force: bool
    deps: tuple[Dep, ...]
    frames: tuple[int, ...] = ()  # a per-chunk task's frames
    frame_deps: tuple[tuple[int, ...], ...] = ()  # and the deps of each (indices into deps)

    @staticmethod
    def of(task: Task) -> "TaskCall":
        """The call that runs ``task``."""
        return TaskCall(task.id, str(task.path), task.force, task.deps, task.frames, task.frame_deps)


class LazyInputs(Mapping):
    """``(stage, frame) -> result``, loaded from the cache when first read, checksum checked.

    Per-frame stages keep what they read (an input is loaded once); a
    per-sequence stage does not, so iterating over all frames of a long
    sequence holds one frame's input at a time. A file whose bytes do not
    match its checksum raises :class:`~workflows.cache.CorruptCacheEntry`.
    """

    def __init__(
        self,
        paths: Mapping[tuple[str, Optional[int]], tuple[Path, Optional[str]]],
        loaders: Mapping[str, Callable[[Path], Any]],
        keep: bool,
    ):
        self._paths = dict(paths)
        self._loaders = loaders
        self._keep = keep
        self._loaded: dict = {}

    def __getitem__(self, key: tuple[str, Optional[int]]) -> Any:
        if key in self._loaded:
            return self._loaded[key]
        path, checksum = self._paths[key]
        value = load_verified(path, self._loaders[key[0]], checksum)
        if self._keep:
            self._loaded[key] = value
        return value

    def __iter__(self) -> Iterator:
        return iter(self._paths)

    def __len__(self) -> int:
        return len(self._paths)


_NOT_COMPUTED = object()


def worker_name() -> str:
    """``host:pid`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"


def execute_task(context: Any, call: TaskCall, specs: Mapping[str, StageSpec], retries: int, *deps: Outcome) -> Outcome:
    """Compute one task, or find it cached, or explain why it cannot run.

    Args:
        context: the run's ``RunContext``.
        call: the task.
        specs: stage name -> spec (for the task's stage and its inputs' loaders).
        retries: extra attempts after a failed one.
        deps: outcomes of ``call.deps``, in the same order.
    """
    start = time.time()
    here = worker_name()
    paths: dict[tuple[str, Optional[int]], tuple[Path, Optional[str]]] = {}
    lacking = []  # per dep: the result is partial because of it
    for dep, outcome in zip(call.deps, deps, strict=True):
        if outcome.ok and outcome.path is not None:
            paths[(dep.id.stage, dep.id.frame)] = (Path(outcome.path), outcome.checksum)
            # A chunk's result is partial for some of its frames only: those are what count.
            lacking.append(bool(set(dep.within) & set(outcome.partial_frames)) if dep.within else outcome.partial)
        elif dep.required:
            why = f"{dep.id.label} {outcome.status}"
            return Outcome(call.id, SKIPPED, started=start, finished=start, worker=here, reason=why)
        else:
            lacking.append(True)  # an optional input failed or was skipped: go on without it
    partial = any(lacking)
    partial_frames = tuple(f for f, ids in zip(call.frames, call.frame_deps) if any(lacking[i] for i in ids))
    final = Path(call.path)
    if not call.force and is_cached(final):
        # A rescheduled task (its worker died after saving) or a concurrent
        # run. Only complete results are saved there, so it beats a partial one.
        return Outcome(call.id, CACHED, str(final), start, time.time(), worker=here, checksum=read_checksum(final))
    spec = specs[call.id.stage]
    inputs = LazyInputs(paths, {name: s.load for name, s in specs.items()}, keep=spec.scope != SEQUENCE_SCOPE)
    target = partial_path(final) if partial else final
    error: Optional[ErrorInfo] = None
    result: Any = _NOT_COMPUTED
    for attempt in range(1, retries + 2):
        try:
            if result is _NOT_COMPUTED:  # a failed save (a full disk) is retried without recomputing
                where = call.frames if spec.scope == CHUNK_SCOPE else call.id.frame
                result = spec.compute(context, call.id.sequence, where, inputs)
            digest = save_result(spec, result, target, checksum_file=not partial)
            done = time.time()
            return Outcome(
                call.id,
                COMPUTED,
                str(target),
                start,
                done,
                attempt,
                here,
                partial=partial,
                checksum=digest,
                partial_frames=partial_frames,
            )
        except CorruptCacheEntry as exc:  # an input is damaged: retrying cannot help, recomputing it can
            error = ErrorInfo.from_exception(exc)
            return Outcome(call.id, FAILED, None, start, time.time(), attempt, here, error, corrupt=(str(exc.path),))
        except Exception as exc:  # a stage's error is data for the report, not a crash
            error = ErrorInfo.from_exception(exc)
    return Outcome(call.id, FAILED, None, start, time.time(), retries + 1, here, error)


def save_result(spec: StageSpec, result: Any, target: Path, checksum_file: bool = True) -> str:
    """Save ``result`` at ``target`` atomically and return its SHA-256.

    The checksum file is written before the result is renamed into place, so
    a result never stands without it; a checksum file without its result
    (the writer died in between) is overwritten by the next save.
    Partial results (``checksum_file`` False) get none: their consumers check
    them against the digest their outcome carries.
    """
    with atomic_path(target, spec.suffix) as tmp:  # an OS error names target (a full disk inside a library)
        spec.save(result, tmp)
        digest = sha256_file(tmp)
        if checksum_file:
            write_checksum(target, digest)
    return digest
