"""The task graph: one task per (sequence, frame, stage) plus per-sequence and per-chunk tasks.

:func:`build_graph` turns ``StageSpec`` declarations and a :class:`RunPlan`
into :class:`Task` objects in dependency order. It

* links each task to the tasks of the frames its inputs name (offsets scaled
  by the dilation); a required input frame the sequence lacks, or one whose
  task is skipped, skips the task (and what depends on it); an optional one
  is simply absent. An optional input that exists is a dependency the task
  can do without at run time (``Dep.required`` False: see
  :func:`workflows.task_runner.execute_task`). A per-chunk task takes the
  inputs of each of its frames, and a frame task that consumes a per-chunk
  stage depends on the chunk holding its frame (:mod:`workflows.chunks`);
* computes every task's cache key, chained through its inputs' keys and,
  for frame stages that declare ``source_files``, the fingerprint of those
  files (``sources``), and for units with a ``SequencePlan.identities``
  entry, that text;
* marks tasks whose result is already in the cache (unless forced; a result
  counts only with its checksum file), asks the caller's ``check`` whether
  each cached result is still current (e.g. whether the files it wrote
  outside the cache are intact: a reason makes the task run again), and
  keeps only what the run needs: the tasks of the final stages (those no
  other stage consumes), the cached tasks ``check`` sends to run again, and,
  recursively, the inputs of any task that must be computed. A cached task stays in the graph (its dependents read its
  file), and so does every skipped task of a planned frame (for the report).

Executors (:mod:`workflows.graph_runners`) run the graph on dask or in-process.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

from workflows.cache import (
    CorruptCacheEntry,
    is_cached,
    load_verified,
    remove_entry,
    result_path,
    stage_digest,
    task_key,
    verify_entry,
)
from workflows.chunks import chunk_index, frames_inputs, within_tag
from workflows.errors import RunOptionsError
from workflows.plan import RunPlan
from workflows.stage import CHUNK_SCOPE, FRAME_SCOPE, SEQUENCE_SCOPE, StageSpec
from workflows.status import CACHED, PENDING, SKIPPED

SourcesFingerprint = Callable[[StageSpec, str, int], str]  # (spec, sequence, frame) -> digest
# (task id, load) -> None when the cached result is current, else why it must run again.
# ``load()`` returns the cached result, checksum verified.
CachedCheck = Callable[["TaskId", Callable[[], Any]], Optional[str]]


@dataclass(frozen=True, order=True)
class TaskId:
    """Which task: stage, sequence and frame (None for a per-sequence stage)."""

    stage: str
    sequence: str
    frame: Optional[int] = None

    @property
    def label(self) -> str:
        """The task in words, for messages."""
        where = "all frames" if self.frame is None else f"frame {self.frame}"
        return f"{self.stage} of sequence {self.sequence}, {where}"


@dataclass(frozen=True)
class Dep:
    """A dependency of a task.

    Attributes:
        id: the task depended on.
        required: False for an optional input: when it fails or is skipped
            the task still runs without it, and its result is partial.
        within: for a dep on a per-chunk task, the frames of the chunk the
            task reads: it is partial only where one of them is (else ()).
    """

    id: TaskId
    required: bool = True
    within: tuple[int, ...] = ()


@dataclass(frozen=True)
class Task:
    """One node of the graph.

    Attributes:
        id: stage, sequence, frame.
        key: cache key (stage config and inputs' keys).
        path: final cache file of the result.
        deps: what it consumes, in a stable order.
        state: ``pending``, ``cached`` or ``skipped`` at build time.
        force: recompute even if the file exists (``--force``).
        reason: why it is skipped (build time), else None.
        frames, frame_deps: a per-chunk task's frames (its id names the first) and each one's deps (indices).
    """

    id: TaskId
    key: str
    path: Path
    deps: tuple[Dep, ...]
    state: str
    force: bool = False
    reason: Optional[str] = None
    frames: tuple[int, ...] = ()
    frame_deps: tuple[tuple[int, ...], ...] = ()


@dataclass
class TaskGraph:
    """Tasks in dependency order (every task after all its deps).

    Attributes:
        tasks: id -> task.
        stage_order: stage names, inputs first.
        rerun: cached tasks that run again because the ``check`` of
            :func:`build_graph` gave a reason, with it.
        repaired: cached results found corrupt while building (deleted, to
            be recomputed), with what was wrong.
    """

    tasks: dict[TaskId, Task] = field(default_factory=dict)
    stage_order: tuple[str, ...] = ()
    rerun: dict[TaskId, str] = field(default_factory=dict)
    repaired: dict[TaskId, str] = field(default_factory=dict)

    def __iter__(self):
        return iter(self.tasks.values())

    def __len__(self) -> int:
        return len(self.tasks)

    def counts(self, state: Optional[str] = None) -> dict[str, int]:
        """Tasks per stage (only those in ``state`` when given), in stage order."""
        out = {name: 0 for name in self.stage_order}
        for task in self.tasks.values():
            if state is None or task.state == state:
                out[task.id.stage] += 1
        return out


def stage_order(specs: Sequence[StageSpec]) -> tuple[str, ...]:
    """Stage names with every stage after its inputs (stable w.r.t. ``specs``).

    Raises:
        ValueError: duplicate names, unknown inputs, cycles, or a per-frame
            stage consuming a per-sequence one.
    """
    by_name: dict[str, StageSpec] = {}
    for spec in specs:
        if spec.name in by_name:
            raise ValueError(f"two stages are named {spec.name!r}")
        by_name[spec.name] = spec
    for spec in specs:
        for inp in spec.inputs:
            if inp.stage not in by_name:
                raise ValueError(f"stage {spec.name} needs unknown stage {inp.stage!r}")
            if by_name[inp.stage].scope == SEQUENCE_SCOPE and spec.scope != SEQUENCE_SCOPE:
                raise ValueError(f"per-{spec.scope} stage {spec.name} cannot consume per-sequence stage {inp.stage}")
            if by_name[inp.stage].scope == CHUNK_SCOPE and spec.scope != FRAME_SCOPE:
                raise ValueError(f"per-{spec.scope} stage {spec.name} cannot consume per-chunk stage {inp.stage}")
    order: list[str] = []
    state: dict[str, str] = {}

    def visit(name: str, chain: tuple[str, ...]) -> None:
        if state.get(name) == "done":
            return
        if state.get(name) == "visiting":
            raise ValueError(f"stage inputs form a cycle: {' -> '.join(chain + (name,))}")
        state[name] = "visiting"
        for inp in by_name[name].inputs:
            visit(inp.stage, chain + (name,))
        state[name] = "done"
        order.append(name)

    for spec in specs:
        visit(spec.name, ())
    return tuple(order)


def downstream_of(specs: Sequence[StageSpec], stages: Iterable[str]) -> set[str]:
    """The given stages and every stage that consumes them, directly or not."""
    names = {s.name for s in specs}
    out = set()
    for stage in stages:
        if stage not in names:
            raise RunOptionsError(
                f"unknown stage {stage!r} given to --force (stages: {', '.join(s.name for s in specs)})"
            )
        out.add(stage)
    changed = True
    while changed:
        changed = False
        for spec in specs:
            if spec.name not in out and any(inp.stage in out for inp in spec.inputs):
                out.add(spec.name)
                changed = True
    return out


class _Builder:
    """Creates tasks on demand, memoised, deps before dependents."""

    def __init__(
        self,
        specs: Sequence[StageSpec],
        plan: RunPlan,
        config: Any,
        dataset_id: str,
        work_dir: Path,
        forced: set[str],
        sources: Optional[SourcesFingerprint],
        check: Optional[CachedCheck] = None,
        verify: frozenset[str] = frozenset(),
    ):
        self.specs = {s.name: s for s in specs}
        self.plan = plan
        self.dataset_id = dataset_id
        self.work_dir = Path(work_dir)
        self.forced = forced
        self.sources = sources
        self.check = check
        self.verify = verify
        self.digests = {s.name: stage_digest(config, s.config_sections) for s in specs}
        self.tasks: dict[TaskId, Task] = {}
        self.chunks: dict = {}  # (sequence, chunk_frames) -> frame -> chunk (workflows.chunks.chunk_index)
        self.rerun: dict[TaskId, str] = {}
        self.repaired: dict[TaskId, str] = {}

    def frame_task(self, stage: str, sequence: str, available: frozenset, frame: int) -> Task:
        tid = TaskId(stage, sequence, frame)
        if tid in self.tasks:
            return self.tasks[tid]
        spec = self.specs[stage]
        deps, reason, _ = self._input_deps(spec, sequence, available, (frame,))
        sources = ""
        if self.sources is not None and spec.source_files is not None and reason is None:
            sources = self.sources(spec, sequence, frame)
        sources += _unit_identity(self.plan, sequence, frame)
        return self._add(tid, spec, deps, reason, sources)

    def chunk_task(self, stage: str, sequence: str, available: frozenset, frames: tuple[int, ...]) -> Task:
        tid = TaskId(stage, sequence, frames[0])
        if tid not in self.tasks:
            deps, reason, per_frame = self._input_deps(self.specs[stage], sequence, available, frames)
            task = self._add(tid, self.specs[stage], deps, reason, frames=frames)
            self.tasks[tid] = dataclasses.replace(task, frame_deps=per_frame)
        return self.tasks[tid]

    def chunk_of(self, stage: str, sequence: str, frame: int) -> Optional[tuple[int, ...]]:
        """The planned frames of the chunk of per-chunk ``stage`` that holds ``frame`` (None: none does)."""
        return chunk_index(self.chunks, self.plan, sequence, self.specs[stage].chunk_frames).get(frame)

    def _input_deps(self, spec: StageSpec, sequence: str, available: frozenset, frames: tuple[int, ...]):
        """A task's deps over ``frames`` (one, or a chunk's); why it is skipped (or None); each frame's dep indices."""
        deps: dict[TaskId, Dep] = {}  # a chunk's frames share inputs: each dep once, in first-seen order
        per_frame: list[list[TaskId]] = []
        reason = None
        for frame in frames:
            per_frame.append([])
            for inp in spec.inputs:
                for offset in inp.offsets:
                    other = frame + offset * self.plan.dilation
                    dep, why = self._dep_task(inp.stage, sequence, available, other)
                    if dep is None or dep.state == SKIPPED:
                        # Known now and the same on every run: absent, like a sequence end.
                        if not inp.optional and reason is None:
                            reason = why or f"{dep.id.label} is skipped"
                        continue
                    known = deps.get(dep.id, Dep(dep.id, not inp.optional))
                    within = (*known.within, other) if dep.frames else ()
                    deps[dep.id] = Dep(dep.id, known.required or not inp.optional, within)
                    per_frame[-1].append(dep.id)
        index = {tid: i for i, tid in enumerate(deps)}
        return list(deps.values()), reason, tuple(tuple(index[t] for t in ids) for ids in per_frame)

    def _dep_task(self, stage: str, sequence: str, available: frozenset, frame: int) -> tuple[Optional[Task], str]:
        """The task of ``stage`` that serves ``frame`` (a frame's, or its chunk's), or None and why there is none."""
        if frame not in available:
            return None, f"needs {stage} of frame {frame}, which sequence {sequence} does not have"
        if self.specs[stage].scope != CHUNK_SCOPE:
            return self.frame_task(stage, sequence, available, frame), ""
        chunk = self.chunk_of(stage, sequence, frame)
        if chunk is None:
            return None, f"needs {stage} of frame {frame}, which the run does not plan"
        return self.chunk_task(stage, sequence, available, chunk), ""

    def sequence_task(self, stage: str, sequence: str, frames: Sequence[int]) -> Task:
        spec = self.specs[stage]
        deps: list[Dep] = []
        reason = None
        for inp in spec.inputs:
            for frame in frames:
                dep = self.tasks[TaskId(inp.stage, sequence, frame)]
                if dep.state == SKIPPED:
                    if not inp.optional and reason is None:
                        reason = f"{dep.id.label} is skipped"
                    continue
                deps.append(Dep(dep.id, required=not inp.optional))
        return self._add(TaskId(stage, sequence, None), spec, deps, reason)

    def _add(self, tid: TaskId, spec: StageSpec, deps: list, reason: Optional[str], sources="", frames=()) -> Task:
        inputs = [(d.id.stage, d.id.frame, self._key_for(d)) for d in deps]
        key = task_key(spec.name, spec.version, self.digests[spec.name], self.dataset_id, inputs, sources)
        path = result_path(self.work_dir, tid.sequence, spec.name, tid.frame, key, spec.suffix)
        force = spec.name in self.forced
        if reason is not None:
            state = SKIPPED
        elif not force and is_cached(path):
            state = CACHED
            why = self._check(tid, spec, path)
            if why is not None:
                state, force = PENDING, True  # force: the worker must not take the cached file either
        else:
            state = PENDING
        task = Task(tid, key, path, tuple(deps), state, force, reason, frames)
        self.tasks[tid] = task
        return task

    def _key_for(self, dep: Dep) -> str:
        """The key a dep adds to its consumer's: a chunk's only through the inputs of the frames it reads."""
        task = self.tasks[dep.id]
        if not dep.within:
            return task.key
        inputs = [(d.stage, d.frame, self.tasks[d].key) for d in frames_inputs(task, dep.within)]
        spec = self.specs[dep.id.stage]  # the chunk's stage, version and config: its code and settings count
        return task_key(spec.name, spec.version, self.digests[spec.name], self.dataset_id, inputs, within_tag(dep))

    def _check(self, tid: TaskId, spec: StageSpec, path: Path) -> Optional[str]:
        """Why a cached result must be computed again (None: it is current)."""
        if self.check is None and spec.name not in self.verify:
            return None
        try:
            if spec.name in self.verify:
                verify_entry(path)
            why = None if self.check is None else self.check(tid, lambda: load_verified(path, spec.load))
        except CorruptCacheEntry as exc:
            remove_entry(path)
            self.repaired[tid] = exc.why
            return exc.why
        if why is not None:
            self.rerun[tid] = why
        return why


def build_graph(
    specs: Sequence[StageSpec],
    plan: RunPlan,
    config: Any,
    dataset_id: str,
    work_dir: Path,
    force: Iterable[str] = (),
    sources: Optional[SourcesFingerprint] = None,
    check: Optional[CachedCheck] = None,
    verify: Iterable[str] = (),
) -> TaskGraph:
    """Build the graph of a run.

    Args:
        specs: the stages (any order; inputs must name stages in ``specs``).
        plan: sequences and frames to process, and the dilation.
        config: the config object the stages' ``config_sections`` point into.
        dataset_id: identifies the source data in cache keys.
        work_dir: the cache folder.
        force: stage names to recompute, with everything downstream of them.
        sources: ``sources(spec, sequence, frame) -> str``, the fingerprint
            of the files a frame task of a stage with ``source_files`` reads
            (:func:`workflows.engine.run_stages` hashes their size and mtime);
            None leaves the files out of the keys.
        check: ``check(task_id, load) -> reason or None`` for every task
            found in the cache (see :data:`CachedCheck`); a reason runs the
            task again (listed in ``TaskGraph.rerun``). A corrupt entry met
            by ``load`` is deleted and recomputed (``TaskGraph.repaired``).
        verify: stages whose cached results are checked against their
            checksums while building (one read of each file); a corrupt one
            is deleted and recomputed (``TaskGraph.repaired``).

    Raises:
        ValueError: inconsistent specs, unknown forced stages, or config
            sections that do not exist.
    """
    order = stage_order(specs)
    forced = downstream_of(specs, force)
    builder = _Builder(specs, plan, config, dataset_id, work_dir, forced, sources, check, frozenset(verify))
    by_name = {s.name: s for s in specs}
    for seq in plan.sequences:
        available = frozenset(seq.available)
        # Frame-major creation order: dask runs earlier submissions first, so
        # whole frames finish early instead of one stage over all frames.
        for frame in seq.frames:
            for name in order:
                if by_name[name].scope == FRAME_SCOPE:
                    builder.frame_task(name, seq.name, available, frame)
                elif by_name[name].scope == CHUNK_SCOPE:
                    builder.chunk_task(name, seq.name, available, builder.chunk_of(name, seq.name, frame))
        for name in order:
            if by_name[name].scope == SEQUENCE_SCOPE:
                builder.sequence_task(name, seq.name, seq.frames)
    consumed = {inp.stage for s in specs for inp in s.inputs}
    # Final stages of planned frames are what the run is for; skipped tasks of
    # planned frames stay too, so that the report says why they were skipped.
    # So do the cached tasks the check sends to run again: what they wrote outside the cache is needed.
    again = builder.rerun.keys() | builder.repaired.keys()
    targets = [
        t
        for t in builder.tasks.values()
        if _is_planned(t, plan) and (t.id.stage not in consumed or t.state == SKIPPED or t.id in again)
    ]
    graph = _needed(builder.tasks, targets, order)
    graph.rerun = {t: why for t, why in builder.rerun.items() if t in graph.tasks}
    graph.repaired = {t: why for t, why in builder.repaired.items() if t in graph.tasks}
    return graph


def _unit_identity(plan: RunPlan, sequence: str, frame: int) -> str:
    """What enters a frame task's key for ``SequencePlan.identities`` ("" for a plain frame)."""
    seq = next(s for s in plan.sequences if s.name == sequence)
    identity = seq.identity(frame)
    return f"|unit:{identity}" if identity else ""


def _is_planned(task: Task, plan: RunPlan) -> bool:
    """A per-sequence task, or a task of a planned frame (not of a neighbour outside the range)."""
    if task.id.frame is None:
        return True
    seq = next(s for s in plan.sequences if s.name == task.id.sequence)
    return task.id.frame in seq.frames


def _needed(tasks: Mapping[TaskId, Task], targets: Sequence[Task], order: tuple[str, ...]) -> TaskGraph:
    keep: set[TaskId] = set()
    stack = [t.id for t in targets]
    while stack:
        tid = stack.pop()
        if tid in keep:
            continue
        keep.add(tid)
        task = tasks[tid]
        if task.state == PENDING:
            stack.extend(d.id for d in task.deps)
    # Creation order already puts deps first; keep it for a frame-major schedule.
    return TaskGraph({tid: t for tid, t in tasks.items() if tid in keep}, order)
