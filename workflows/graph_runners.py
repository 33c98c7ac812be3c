"""Running a :class:`TaskGraph`: on a dask cluster, or in-process in dependency order.

Both executors call :func:`workflows.task_runner.execute_task` for every pending
task, report each :class:`Outcome` through a callback as soon as it is known,
and return all outcomes. Tasks already cached or skipped at build time get
their outcome without running.

On dask every pending task is submitted up front with ``client.submit``
(explicit keys, its dependencies passed as futures), so dask's scheduler
decides order and placement and reschedules the tasks of lost workers. The
run's context and specs are submitted once as shared tasks that every stage
task depends on, instead of being pickled into each task.
"""

from __future__ import annotations

import traceback
import uuid
from typing import Any, Callable, Mapping, Optional

from workflows.graph import Task, TaskGraph, TaskId
from workflows.stage import StageSpec
from workflows.status import CACHED, CANCELLED, FAILED, PENDING, SKIPPED
from workflows.task_runner import ErrorInfo, Outcome, TaskCall, execute_task

OutcomeCallback = Callable[[Outcome], None]


def build_time_outcome(task: Task) -> Optional[Outcome]:
    """The outcome of a task that does not run (cached or skipped at build time)."""
    if task.state == CACHED:
        return Outcome(task.id, CACHED, str(task.path))
    if task.state != PENDING:
        return Outcome(task.id, SKIPPED, reason=task.reason)
    return None


def _cancel_rest(graph: TaskGraph, outcomes: dict[TaskId, Outcome], on_outcome: OutcomeCallback, why: str) -> None:
    for task in graph:
        if task.id not in outcomes:
            outcomes[task.id] = Outcome(task.id, CANCELLED, reason=why)
            on_outcome(outcomes[task.id])


def _report_build_time(graph: TaskGraph, outcomes: dict[TaskId, Outcome], on_outcome: OutcomeCallback) -> None:
    for task in graph:
        known = build_time_outcome(task)
        if known is not None:
            outcomes[task.id] = known
            on_outcome(known)


def run_in_process(
    graph: TaskGraph,
    context: Any,
    specs: Mapping[str, StageSpec],
    retries: int,
    fail_fast: bool,
    on_outcome: OutcomeCallback,
) -> dict[TaskId, Outcome]:
    """Run every pending task here, one after the other (``--workers 0``)."""
    outcomes: dict[TaskId, Outcome] = {}
    _report_build_time(graph, outcomes, on_outcome)
    for task in graph:
        if task.id in outcomes:
            continue
        deps = [outcomes[d.id] for d in task.deps]
        outcome = execute_task(context, TaskCall.of(task), specs, retries, *deps)
        outcomes[task.id] = outcome
        on_outcome(outcome)
        if fail_fast and outcome.status == FAILED and not outcome.corrupt:
            _cancel_rest(graph, outcomes, on_outcome, f"--fail-fast after {outcome.id.label} failed")
            break
    return outcomes


def _constant(value: Any) -> Any:
    return value


def _dask_key(task: Task, token: str) -> str:
    frame = "seq" if task.id.frame is None else f"{task.id.frame:06d}"
    return f"{task.id.stage}-{task.id.sequence}-{frame}-{task.key}-{token}"


def run_on_dask(
    client: Any,
    graph: TaskGraph,
    context: Any,
    specs: Mapping[str, StageSpec],
    retries: int,
    fail_fast: bool,
    on_outcome: OutcomeCallback,
) -> dict[TaskId, Outcome]:
    """Submit the graph to ``client`` (a ``distributed.Client``) and collect outcomes."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]  # keys of one run never collide with another run's on a shared scheduler
    outcomes: dict[TaskId, Outcome] = {}
    _report_build_time(graph, outcomes, on_outcome)
    context_f = client.submit(_constant, context, key=f"run-context-{token}", pure=False)
    specs_f = client.submit(_constant, dict(specs), key=f"run-specs-{token}", pure=False)
    futures: dict[TaskId, Any] = {}
    for task in graph:
        if task.id in outcomes:
            continue
        deps = [futures[d.id] if d.id in futures else outcomes[d.id] for d in task.deps]
        futures[task.id] = client.submit(
            execute_task, context_f, TaskCall.of(task), specs_f, retries, *deps, key=_dask_key(task, token), pure=False
        )
    by_key = {f.key: (tid, f) for tid, f in futures.items()}
    deferred: list[TaskId] = []
    stopped = False
    try:
        for future in as_completed(list(futures.values()), loop=client.loop):
            tid, _ = by_key[future.key]
            task = graph.tasks[tid]
            outcome = _outcome_of(future, task, futures)
            if future.status == "error" and outcome.status == SKIPPED:
                deferred.append(tid)  # erred by dask for an upstream loss: decided below
                continue
            outcomes[tid] = outcome
            on_outcome(outcome)
            if fail_fast and outcome.status == FAILED and not outcome.corrupt:
                client.cancel([f for t, f in futures.items() if t not in outcomes])
                _cancel_rest(graph, outcomes, on_outcome, f"--fail-fast after {outcome.id.label} failed")
                stopped = True
                break
        if not stopped:
            _rerun_tolerant(client, graph, deferred, outcomes, on_outcome, (context_f, specs_f, retries, token))
    finally:
        # Release everything on the scheduler: results live in the cache, not in dask.
        client.cancel([context_f, specs_f, *futures.values()])
    return outcomes


def _rerun_tolerant(
    client: Any, graph: TaskGraph, deferred: list, outcomes: dict, on_outcome: OutcomeCallback, shared: tuple
) -> None:
    """Decide the tasks dask erred only because an upstream task was lost.

    dask errs every dependent of a task it gave up on (``KilledWorker``),
    transitively, including tasks for which the lost result is an optional
    input and that should go on without it. Once every input's outcome is
    known (dependency order), a task with a failed required input is
    skipped with that reason; the others are submitted again with their
    inputs' outcomes as plain values, so ``execute_task`` drops the failed
    optional ones (a partial result).
    """
    context_f, specs_f, retries, token = shared
    wanted = set(deferred)
    for tid in (t for t in graph.tasks if t in wanted):  # dependency order
        task = graph.tasks[tid]
        deps = [outcomes.get(d.id) for d in task.deps]
        missing = next(
            (f"{d.id.label} {o.status}" for d, o in zip(task.deps, deps) if o is not None and d.required and not o.ok),
            None,
        )
        if any(o is None for o in deps):
            outcome = Outcome(tid, SKIPPED, reason="an input's outcome is unknown")
        elif missing is not None:
            outcome = Outcome(tid, SKIPPED, reason=missing)
        else:
            call = TaskCall.of(task)
            key = _dask_key(task, token) + "-rerun"
            outcome = client.submit(
                execute_task, context_f, call, specs_f, retries, *deps, key=key, pure=False
            ).result()
        outcomes[tid] = outcome
        on_outcome(outcome)


def _outcome_of(future: Any, task: Task, futures: Mapping[TaskId, Any]) -> Outcome:
    """A finished future's outcome; dask-level errors become failures or skips."""
    from distributed.client import FutureCancelledError

    if future.status == "cancelled":
        return Outcome(task.id, CANCELLED, reason="cancelled on the scheduler")
    if future.status != "error":
        # "finished", or back to pending because the worker holding the result
        # died since: result() then waits for dask to recompute it (the task
        # finds its file in the cache and returns at once).
        try:
            return future.result()
        except FutureCancelledError:
            return Outcome(task.id, CANCELLED, reason="cancelled on the scheduler")
        except Exception:  # noqa: BLE001 - erred meanwhile; described below
            pass
    # Only dask raises here (e.g. KilledWorker after repeated worker deaths):
    # execute_task returns stage errors as outcomes. dask marks the dependents
    # of an erred task erred too: those are skips, not failures of their own.
    for dep in task.deps:
        upstream = futures.get(dep.id)
        if upstream is not None and upstream.status == "error":
            return Outcome(task.id, SKIPPED, reason=f"{dep.id.label} did not run (dask gave up on it or on its inputs)")
    exc = future.exception()
    if exc is None:  # not erred after all (a race with a worker's death): keep waiting for it
        return _outcome_of(future, task, futures)
    tb = future.traceback()
    text = "".join(traceback.format_exception(type(exc), exc, tb)) if tb is not None else repr(exc)
    return Outcome(task.id, FAILED, error=ErrorInfo.from_exception(exc, text), reason="dask could not run the task")
