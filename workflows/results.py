"""One stage's results for chosen frames, outside a run: found in the cache and verified, or computed into it.

A command that needs a stage's result for some frames and starts no run
(``datagen pointcloud``: the static depth of each keyframe of a
``build-masks`` run) asks :class:`StageResults`. It plans the stage, and the
stages upstream of it, with :func:`workflows.graph.build_graph` exactly as
:func:`workflows.run_stages` does (the same keys, the same source
fingerprints, the same default work directory), so it reads and writes the
very files a run reads and writes. Then, per frame:

* a result in the cache is loaded; its bytes were checked against its
  checksum while planning, and a corrupt entry (truncated, damaged, no
  checksum file) was deleted there and counts as missing;
* a missing one is computed in this process with the stage's ``compute``,
  after what it needs upstream when that is missing too, and saved into the
  cache with its checksum, under the work directory's lock, so a later run
  finds it; an input found corrupt then is deleted, and the frame computed
  again once;
* a task that fails, or that is skipped for a missing required input,
  raises :class:`~workflows.errors.TaskFailed` naming the task and why.

There are no retries, no run report and no manifest: the cache belongs to
the runs, and this only fills in what they would have computed.
"""

from __future__ import annotations

import contextlib
import functools
from pathlib import Path
from typing import Any, Iterator, Mapping, Optional, Sequence, Union

from workflows.cache import remove_entry, work_dir_for, work_dir_lock
from workflows.context import RunContext
from workflows.errors import TaskFailed
from workflows.fingerprint import stage_sources
from workflows.graph import TaskGraph, TaskId, build_graph
from workflows.graph_runners import build_time_outcome
from workflows.plan import RunPlan
from workflows.stage import FRAME_SCOPE, StageSpec
from workflows.status import CACHED, PENDING
from workflows.task_runner import Outcome, TaskCall, execute_task


class _NotMade(Exception):
    """A task of the chain did not give a result (turned into :class:`TaskFailed`, or repaired once)."""

    def __init__(self, outcome: Outcome):
        super().__init__(outcome.problem)
        self.outcome = outcome


class StageResults:
    """The results of one frame stage for the frames of a plan, each from the cache or computed into it.

    Args:
        specs: the pipeline's stages, as :func:`workflows.run_stages` gets
            them (``stage`` and the stages upstream of it are used; the
            others change nothing).
        stage: the per-frame stage whose results are wanted.
        plan: the frames wanted per sequence (``SequencePlan.frames``), the
            frames each sequence has, and the dilation, as the run planned them.
        context: the run's context (dataset, config, output folder, device,
            resources): the cache keys come from it.
        work_dir: the stage cache (``workflow.work_dir``); None is the run
            default, ``<context.out_dir>/.work``.

    Attributes:
        work_dir: the stage cache.
        loaded: results served from the cache so far.
        computed: results computed (and cached) so far.

    Raises:
        ValueError: ``stage`` is unknown or per sequence, or the specs are
            inconsistent (as :func:`workflows.run_stages`).
    """

    def __init__(
        self,
        specs: Sequence[StageSpec],
        stage: str,
        plan: RunPlan,
        context: RunContext,
        work_dir: Optional[Union[str, Path]] = None,
    ):
        by_name = {s.name: s for s in specs}
        if stage not in by_name:
            raise ValueError(f"unknown stage {stage!r} (stages: {', '.join(by_name)})")
        if by_name[stage].scope != FRAME_SCOPE:
            raise ValueError(f"stage {stage} is per {by_name[stage].scope}; StageResults serves per-frame stages")
        self.stage = stage
        self.specs = {name: by_name[name] for name in _upstream(by_name, stage)}
        self.plan = plan
        self.context = context
        self.work_dir = work_dir_for(context.out_dir, work_dir)
        self.loaded = 0
        self.computed = 0
        self._held = False  # this object holds the work directory's lock
        self._graph = self._plan()
        self._outcomes: dict[TaskId, Outcome] = {}  # what the tasks computed here gave, and cached inputs

    @property
    def missing(self) -> int:
        """Planned frames whose result is not in the cache (or was corrupt) and not computed yet."""
        made = {tid for tid, o in self._outcomes.items() if o.ok}
        return sum(t.state == PENDING and t.id not in made for t in self._graph if t.id.stage == self.stage)

    def path(self, sequence: str, frame: int) -> Path:
        """The cache file of a frame's result (where a run reads and writes it).

        Raises:
            KeyError: the frame is not planned.
        """
        return self._graph.tasks[TaskId(self.stage, sequence, frame)].path

    @contextlib.contextmanager
    def session(self) -> Iterator["StageResults"]:
        """Hold the work directory's lock for the block, when some result is missing (else there is none to hold).

        Raises:
            workflows.errors.WorkDirBusy: a run or another command holds it.
        """
        if not self.missing:
            yield self
            return
        with self._locked():
            yield self

    def get(self, sequence: str, frame: int) -> Any:
        """The result of ``frame`` of ``sequence``: loaded from the cache, or computed and cached.

        Computing takes the work directory's lock unless :meth:`session` holds it.

        Raises:
            KeyError: the frame is not planned.
            workflows.errors.TaskFailed: the task, or one it needs, failed or is skipped.
            workflows.errors.WorkDirBusy: the result must be computed and another command holds the lock.
        """
        tid = TaskId(self.stage, sequence, frame)
        task = self._graph.tasks[tid]
        load = self.specs[self.stage].load
        if task.state == CACHED and task.path.is_file():
            self.loaded += 1
            return load(task.path)
        with self._locked():
            if task.state == CACHED:
                self._replan()  # deleted since it was planned: its inputs must be planned too
            outcome = self._made(tid)
        if outcome.status == CACHED:
            self.loaded += 1  # another command saved it meanwhile
        else:
            self.computed += 1
        return load(Path(outcome.path))

    def _plan(self) -> TaskGraph:
        ctx = self.context
        sources = functools.partial(stage_sources, ctx)
        specs, work = list(self.specs.values()), self.work_dir
        return build_graph(specs, self.plan, ctx.config, ctx.dataset_id, work, (), sources, verify=[self.stage])

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        if self._held:
            yield
            return
        with work_dir_lock(self.work_dir):
            self._held = True
            try:
                yield
            finally:
                self._held = False

    def _made(self, tid: TaskId) -> Outcome:
        """The task's outcome, made with its chain; a corrupt input is deleted and the chain planned again, once."""
        try:
            return self._outcome(tid)
        except _NotMade as exc:
            if not exc.outcome.corrupt:
                raise _failure(exc.outcome) from None
            for path in exc.outcome.corrupt:
                remove_entry(Path(path))
        self._replan()
        try:
            return self._outcome(tid)
        except _NotMade as exc:
            raise _failure(exc.outcome) from None

    def _replan(self) -> None:
        self._graph = self._plan()
        self._outcomes = {}

    def _outcome(self, tid: TaskId) -> Outcome:
        """Run ``tid`` after the tasks it needs (in this process, no retries); raises :class:`_NotMade` on a failure."""
        outcome = self._outcomes.get(tid)
        if outcome is None:
            task = self._graph.tasks[tid]
            outcome = build_time_outcome(task)
            if outcome is None:
                deps = [self._outcome(d.id) for d in task.deps]
                outcome = execute_task(self.context, TaskCall.of(task), self.specs, 0, *deps)
            self._outcomes[tid] = outcome
        if not outcome.ok:
            raise _NotMade(outcome)
        return outcome


def _failure(outcome: Outcome) -> TaskFailed:
    return TaskFailed(outcome.id.label, outcome.problem or outcome.status)


def _upstream(specs: Mapping[str, StageSpec], stage: str) -> list[str]:
    """``stage`` and every stage it consumes, directly or not, in ``specs`` order (the graph rejects unknown names)."""
    needed: set[str] = set()
    stack = [stage]
    while stack:
        name = stack.pop()
        if name in needed or name not in specs:
            continue
        needed.add(name)
        stack.extend(inp.stage for inp in specs[name].inputs)
    return [name for name in specs if name in needed]
