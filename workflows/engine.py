"""The entry point the CLI commands call: :func:`run_stages`."""

from __future__ import annotations

import functools
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence, TextIO

from base import remove_temp_files
from workflows.cache import partial_path, remove_entry, work_dir_for, work_dir_lock
from workflows.cluster import ClusterOptions, Connection, connect
from workflows.context import RunContext
from workflows.errors import RunOptionsError
from workflows.fingerprint import stage_sources
from workflows.graph import CachedCheck, Task, TaskGraph, TaskId, build_graph, downstream_of
from workflows.graph_runners import run_in_process, run_on_dask
from workflows.plan import RunPlan
from workflows.progress import RunProgress, format_summary
from workflows.report import REPORT_NAME, RunReport, run_status, stage_stats, write_manifest
from workflows.stage import StageSpec
from workflows.status import CACHED, CANCELLED, PENDING, SKIPPED
from workflows.task_runner import Outcome


@dataclass(frozen=True)
class RunOptions:
    """How to run (the CLI fills these from flags and the ``workflow`` config section).

    Attributes:
        work_dir: the stage cache; None = ``<out_dir>/.work``.
        report_path: None = ``<out_dir>/run-report.json``.
        retries: extra attempts of a failing task (``workflow.retries``).
        fail_fast: stop at the first failure.
        force: stages to recompute, with everything downstream of them.
        progress: draw progress (bars on a TTY, log lines otherwise).
        temp_dirs: the folders besides the work dir cleared (recursively) of
            killed writers' temporary files at the start; None = all of
            ``out_dir``. A command whose output folder also holds a user's
            files (a dataset root) names only the folders it owns, or none.
    """

    work_dir: Optional[Path] = None
    report_path: Optional[Path] = None
    retries: int = 2
    fail_fast: bool = False
    force: tuple[str, ...] = ()
    progress: bool = True
    temp_dirs: Optional[tuple[Path, ...]] = None


@dataclass(frozen=True)
class RunHooks:
    """What a command does around a run, in its process and inside the work-directory lock.

    None of these travel to workers.

    Attributes:
        check_cached: ``check_cached(task_id, load) -> reason or None``, asked
            for every task found in the cache while the graph is built
            (:data:`workflows.graph.CachedCheck`); a reason runs the task
            again, e.g. because the files it wrote outside the cache are
            missing or differ. ``load()`` gives the cached result.
        prepare: ``prepare(to_compute)`` after a graph is built and before
            any of its tasks runs (once per round, see :func:`run_stages`):
            ``to_compute`` lists the ids (``stage``, ``sequence``, ``frame``)
            of the tasks the round is about to compute, in graph order.
        finish: ``finish(report)`` once every task has ended, after the
            report and the manifest are written and while partial results
            are still readable at their outcomes' paths.
    """

    check_cached: Optional[CachedCheck] = None
    prepare: Optional[Callable[[tuple[TaskId, ...]], None]] = None
    finish: Optional[Callable[[RunReport], None]] = None


def check_options(specs: Sequence[StageSpec], options: RunOptions) -> None:
    """Refuse options that do not fit the stages, before anything is written.

    Raises:
        workflows.errors.RunOptionsError: negative retries, an unknown ``--force`` stage.
    """
    if options.retries < 0:
        raise RunOptionsError(f"retries must be >= 0, got {options.retries}")
    downstream_of(specs, options.force)


def run_stages(
    specs: Sequence[StageSpec],
    plan: RunPlan,
    context: RunContext,
    cluster: ClusterOptions = ClusterOptions(),
    options: RunOptions = RunOptions(),
    stream: Optional[TextIO] = None,
    hooks: RunHooks = RunHooks(),
) -> RunReport:
    """Run ``specs`` over ``plan``: cached, resumable, on the cluster ``cluster`` describes.

    Prints where it runs, progress and a summary to ``stream`` (stderr by
    default); writes ``run-report.json`` and the cache manifest. The caller
    turns ``report.exit_code`` into the process exit status.

    A task that finds one of its inputs corrupt (its bytes do not match its
    checksum) fails without retries; once the graph has run, those entries
    are deleted and a second round recomputes them and what failed or was
    partial because of them, once. The report lists them (``repaired``).

    Raises:
        workflows.errors.RunOptionsError: an unknown ``--force`` stage, negative retries.
        workflows.errors.WorkDirBusy: another run is using the work directory.
        workflows.errors.ClusterError: bad cluster options or no scheduler.
        ValueError: inconsistent specs or config sections (a bug in the caller).
        OSError: the report, the manifest or a hook could not write (e.g. a full disk).
        KeyboardInterrupt: after writing a report with status ``interrupted``.

    The first three derive from :class:`workflows.errors.WorkflowError`.
    """
    stream = stream or sys.stderr
    out_dir = Path(context.out_dir)
    report_path = Path(options.report_path) if options.report_path is not None else out_dir / REPORT_NAME
    check_options(specs, options)  # before anything is written
    run = _Run(specs, plan, context, options, hooks, stream)
    with work_dir_lock(run.work_dir):
        try:
            report = run.execute(cluster)
            write_manifest(run.work_dir, run.rounds.keys(), report.outcomes, report.started)
            report.write(report_path)
            if hooks.finish is not None and not run.interrupted:
                hooks.finish(report)
        finally:
            _remove_partial_results(run.outcomes.values())
    _say(stream, format_summary(report, str(report_path)))
    if run.interrupted:
        raise KeyboardInterrupt
    return report


class _Run:
    """One call of :func:`run_stages` inside the work-directory lock: its graphs, rounds and outcomes.

    ``outcomes`` fills as tasks end (kept on an interrupt); ``interrupted``
    says whether Ctrl-C stopped the run.
    """

    def __init__(
        self,
        specs: Sequence[StageSpec],
        plan: RunPlan,
        context: RunContext,
        options: RunOptions,
        hooks: RunHooks,
        stream: TextIO,
    ):
        self.specs = specs
        self.specs_by_name = {s.name: s for s in specs}
        self.plan = plan
        self.context = context
        self.options = options
        self.hooks = hooks
        self.stream = stream
        self.work_dir = work_dir_for(context.out_dir, options.work_dir)
        self.outcomes: dict[TaskId, Outcome] = {}
        self.rounds: Optional[_Rounds] = None
        self.interrupted = False
        self.started = self.setup_s = self.finished = 0.0  # wall-clock seconds, setup seconds
        self.removed = 0  # leftovers of killed writers removed at the start

    def execute(self, cluster: ClusterOptions) -> RunReport:
        """Clear leftovers, build the graph, run it (and the repair round) on the cluster; the run's report."""
        self.started = time.time()
        temp_dirs = (Path(self.context.out_dir),) if self.options.temp_dirs is None else self.options.temp_dirs
        self.removed = remove_temp_files(self.work_dir, *temp_dirs)
        graph = self._graph(self.options.force, self.hooks.check_cached)
        _say(self.stream, _graph_line(graph, self.work_dir, self.removed))
        self._prepare(graph)
        self.rounds = _Rounds(graph)
        # Nothing to compute (a finished run, re-run): no cluster to start.
        where = cluster if sum(graph.counts(PENDING).values()) else ClusterOptions(workers=0)
        with connect(where) as conn:
            dashboard = f"; dashboard {conn.dashboard}" if conn.dashboard else ""
            _say(self.stream, f"running on {conn.description}{dashboard}")
            self.setup_s = time.time() - self.started
            try:
                self._run_graph(conn, graph)
                self._repair(conn, graph)
            except KeyboardInterrupt:
                self.interrupted = True
            self.finished = time.time()  # before the cluster shuts down
        return self._report(graph, conn)

    def _report(self, graph: TaskGraph, conn: Connection) -> RunReport:
        """The report of the rounds run, from every outcome known."""
        done = [self.outcomes[t] for t in self.rounds.tasks if t in self.outcomes]
        return RunReport(
            status=run_status(done, self.interrupted),
            stages=stage_stats(graph.stage_order, done, self.rounds.counts()),
            outcomes=done,
            cluster=conn.description,
            dashboard=conn.dashboard,
            started=self.started,
            finished=self.finished,
            frames=self.plan.frame_count,
            removed_temp_files=self.removed,
            setup_s=self.setup_s,
            rerun=_listed(graph.rerun),
            repaired=_listed(self.rounds.repaired),
        )

    def _graph(self, force: Iterable[str], check: Optional[CachedCheck]) -> TaskGraph:
        ctx = self.context
        sources = functools.partial(stage_sources, ctx)
        return build_graph(self.specs, self.plan, ctx.config, ctx.dataset_id, self.work_dir, force, sources, check)

    def _prepare(self, graph: TaskGraph) -> None:
        if self.hooks.prepare is not None:
            self.hooks.prepare(tuple(t.id for t in graph if t.state == PENDING))

    def _repair(self, conn: Connection, graph: TaskGraph) -> None:
        """The second round, once: delete the corrupt entries the first round met and run what needs them."""
        corrupt = _corrupt_entries(graph, self.outcomes)
        if not corrupt or any(o.status == CANCELLED for o in self.outcomes.values()):
            return
        _say(self.stream, _repair_line(corrupt))
        for path, _ in corrupt.values():
            remove_entry(Path(path))
        _remove_partial_results(self.outcomes.values())  # their tasks run again in this round
        done_ok = {t for t, o in self.outcomes.items() if o.ok and not o.partial}
        again = self._graph((), _skip_done(done_ok, self.hooks.check_cached))  # the corrupt entries are pending
        self._prepare(again)
        self.rounds.add(again, {tid: why for tid, (_, why) in corrupt.items()})
        self._run_graph(conn, again)

    def _run_graph(self, conn: Connection, graph: TaskGraph) -> None:
        """Run one round, recording outcomes as they come (kept on an interrupt).

        In a repair round a task the first round ran keeps its first outcome
        unless it ran again (the second round finds its result cached).
        """
        outcomes, options = self.outcomes, self.options
        progress = RunProgress(graph.counts(), self.stream, enabled=options.progress)
        with progress:

            def on_outcome(outcome: Outcome) -> None:
                first = outcomes.get(outcome.id)
                if not (outcome.status == CACHED and first is not None and first.ok):
                    outcomes[outcome.id] = outcome
                progress.update(outcome)

            args = (graph, self.context, self.specs_by_name, options.retries, options.fail_fast, on_outcome)
            if conn.client is None:
                run_in_process(*args)
            else:
                run_on_dask(conn.client, *args)


class _Rounds:
    """The tasks of one or two rounds of a run, in order, and what the repair round mended."""

    def __init__(self, graph: TaskGraph):
        self.graph = graph
        self.tasks: dict[TaskId, Task] = dict(graph.tasks)
        self.repaired: dict[TaskId, str] = dict(graph.repaired)

    def add(self, graph: TaskGraph, repaired: dict[TaskId, str]) -> None:
        for tid, task in graph.tasks.items():
            self.tasks[tid] = task
        self.repaired.update(repaired)

    def counts(self) -> dict[str, int]:
        out = {name: 0 for name in self.graph.stage_order}
        for tid in self.tasks:
            out[tid.stage] += 1
        return out

    def keys(self) -> dict[TaskId, str]:
        return {tid: t.key for tid, t in self.tasks.items()}


def _corrupt_entries(graph: TaskGraph, outcomes: dict) -> dict[TaskId, tuple[str, str]]:
    """Producer task -> (its corrupt file, what was wrong), from the failures that named one."""
    by_path = {str(t.path): tid for tid, t in graph.tasks.items()}
    by_path.update({str(partial_path(t.path)): tid for tid, t in graph.tasks.items()})
    found: dict[TaskId, tuple[str, str]] = {}
    for o in outcomes.values():
        for path in o.corrupt:
            tid = by_path.get(path)
            if tid is not None and tid not in found:
                found[tid] = (path, o.error.message if o.error else "corrupt")
    return found


def _skip_done(done: set, check: Optional[CachedCheck]) -> CachedCheck:
    """The repair round's check: results this run already made or confirmed are current."""

    def checked(tid: TaskId, load) -> Optional[str]:
        if tid in done or check is None:
            return None
        return check(tid, load)

    return checked


def _listed(items: dict[TaskId, str]) -> list[dict]:
    return [{"sequence": t.sequence, "frame": t.frame, "stage": t.stage, "reason": why} for t, why in items.items()]


def _repair_line(corrupt: dict) -> str:
    names = "; ".join(f"{tid.label}: {why}" for tid, (_, why) in list(corrupt.items())[:3])
    more = f" and {len(corrupt) - 3} more" if len(corrupt) > 3 else ""
    return f"recomputing {len(corrupt)} corrupt cache entr{'y' if len(corrupt) == 1 else 'ies'} ({names}{more})"


def _remove_partial_results(outcomes: Iterable[Outcome]) -> None:
    """Partial results served this run's consumers; they must never look cached."""
    for o in outcomes:
        if o.partial and o.path:
            Path(o.path).unlink(missing_ok=True)


def _graph_line(graph: TaskGraph, work_dir: Path, removed: int) -> str:
    pending = sum(graph.counts(PENDING).values())
    cached = sum(graph.counts(CACHED).values())
    skipped = sum(graph.counts(SKIPPED).values())
    text = f"{len(graph)} tasks: {pending} to compute, {cached} cached in {work_dir}"
    if skipped:
        text += f", {skipped} skipped"
    if removed:
        text += f" (removed {removed} partial file(s) of an interrupted run)"
    return text


def _say(stream: TextIO, text: str) -> None:
    stream.write(text + "\n")
    stream.flush()
