"""A generic engine for staged dask workflows: stage contract, graph, cache and resume, clusters.

Nothing here knows what a stage computes or what a dataset is: a pipeline
(``datagen``'s) declares its stages and supplies its per-process resources,
such as dataset readers. Other packages import only the names below, from
``workflows`` itself (docs/scaling.md, "For stage authors"); the submodules
are the engine's own.

The stage contract (:mod:`workflows.stage`, :mod:`workflows.context`):

* :class:`StageSpec`, :class:`StageInput`, :data:`SEQUENCE_SCOPE`: a stage,
  what it consumes from which neighbouring frames, and its scope.
* :class:`RunContext`, :class:`Resource`: what a stage's ``compute`` gets
  besides its inputs, and the per-process objects a pipeline supplies.
* :class:`RunPlan`, :class:`SequencePlan`: which frames of which sequences.

Running (:mod:`workflows.engine`):

* :func:`run_stages` runs the stages over a plan, cached and resumable, on
  the cluster :class:`ClusterOptions` describe, with :class:`RunOptions`
  (cache folder, retries, ``--fail-fast``, ``--force``) and the command's
  :class:`RunHooks` (check a cached task, prepare, finish); it returns a
  :class:`RunReport` (``exit_code``, ``failed``, ``skipped``, ``outcomes``:
  one :class:`Outcome` per task, with ``ok``, ``computed``, ``cancelled``,
  ``partial``, ``problem`` and ``read_result(load)``), written to
  :data:`REPORT_NAME` in the output folder.
* :func:`check_options` refuses bad options before a command writes anything;
  :func:`check_cluster` refuses a ``--listen`` address that is not this
  machine's and a scheduler that does not answer, likewise.
* :func:`add_cluster_options`, :func:`cluster_from_args` and
  :func:`run_options_from_args` are the shared command-line flags.

Outside a run:

* :class:`StageResults`: one frame stage's results for chosen frames, found
  in a run's cache and verified, or computed into it (under the work
  directory's lock) when missing or corrupt, with the keys a run uses; a
  result it cannot make raises :class:`TaskFailed`.
* :func:`folder_lock`: one command at a time in a folder (the engine's own
  work-directory lock is one).

Errors: :class:`WorkflowError` (a run that cannot start as asked; exit code
2 in the CLI) and its :class:`WorkDirBusy` (a folder another command holds).
"""

from __future__ import annotations

from base import lazy_exports

_EXPORTS = {
    "add_cluster_options": "workflows.cli_options",
    "cluster_from_args": "workflows.cli_options",
    "run_options_from_args": "workflows.cli_options",
    "ClusterOptions": "workflows.cluster",
    "check_cluster": "workflows.cluster",
    "Resource": "workflows.context",
    "RunContext": "workflows.context",
    "RunHooks": "workflows.engine",
    "RunOptions": "workflows.engine",
    "check_options": "workflows.engine",
    "run_stages": "workflows.engine",
    "TaskFailed": "workflows.errors",
    "WorkDirBusy": "workflows.errors",
    "WorkflowError": "workflows.errors",
    "folder_lock": "workflows.locks",
    "RunPlan": "workflows.plan",
    "SequencePlan": "workflows.plan",
    "REPORT_NAME": "workflows.report",
    "RunReport": "workflows.report",
    "StageResults": "workflows.results",
    "CHUNK_SCOPE": "workflows.stage",
    "SEQUENCE_SCOPE": "workflows.stage",
    "StageInput": "workflows.stage",
    "StageSpec": "workflows.stage",
    "Outcome": "workflows.task_runner",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
