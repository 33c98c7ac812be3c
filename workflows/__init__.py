"""A generic engine for staged dask workflows: stage contract, graph, cache and resume, clusters.

Entry points (docs/scaling.md):

* :func:`run_stages` runs ``StageSpec`` s over a :class:`RunPlan` with a
  :class:`RunContext`, on the cluster :class:`ClusterOptions` describe, with
  :class:`RunOptions` (cache folder, retries, ``--fail-fast``, ``--force``),
  and returns a :class:`RunReport`.
* :mod:`workflows.cli_options` adds the shared command-line flags and turns
  them into those options.

Nothing here knows what a stage computes or what a dataset is: a pipeline
(``datagen``'s) declares its stages (:mod:`workflows.stage`) and supplies its
per-process resources, such as dataset readers, through
:class:`workflows.context.Resource`.
"""

from __future__ import annotations

from base import lazy_exports

_EXPORTS = {
    "CorruptCacheEntry": "workflows.cache",
    "load_verified": "workflows.cache",
    "remove_entry": "workflows.cache",
    "verify_entry": "workflows.cache",
    "work_dir_lock": "workflows.cache",
    "add_cluster_options": "workflows.cli_options",
    "cluster_from_args": "workflows.cli_options",
    "run_options_from_args": "workflows.cli_options",
    "ClusterOptions": "workflows.cluster",
    "Resource": "workflows.context",
    "RunContext": "workflows.context",
    "DEFAULT_WORK_DIR": "workflows.engine",
    "RunHooks": "workflows.engine",
    "RunOptions": "workflows.engine",
    "check_options": "workflows.engine",
    "run_stages": "workflows.engine",
    "WorkDirBusy": "workflows.errors",
    "WorkflowError": "workflows.errors",
    "files_fingerprint": "workflows.fingerprint",
    "Task": "workflows.graph",
    "TaskGraph": "workflows.graph",
    "build_graph": "workflows.graph",
    "exclusive_lock": "workflows.locks",
    "RunPlan": "workflows.plan",
    "SequencePlan": "workflows.plan",
    "REPORT_NAME": "workflows.report",
    "RunReport": "workflows.report",
    "SEQUENCE_SCOPE": "workflows.stage",
    "StageInput": "workflows.stage",
    "StageSpec": "workflows.stage",
    "CACHED": "workflows.status",
    "CANCELLED": "workflows.status",
    "COMPUTED": "workflows.status",
    "FAILED": "workflows.status",
    "OK_STATES": "workflows.status",
    "PENDING": "workflows.status",
    "SKIPPED": "workflows.status",
    "Outcome": "workflows.task_runner",
    "TaskCall": "workflows.task_runner",
    "execute_task": "workflows.task_runner",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
