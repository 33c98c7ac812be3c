"""The errors the engine raises on purpose.

Everything :func:`workflows.run_stages` raises for conditions a user can fix
derives from :class:`WorkflowError` (the CLI: exit code 2), so a command
maps the whole family to one message and one exit status without listing
each class. A stage's own exceptions never escape a run: they are recorded
in the run report. Outside a run, :class:`workflows.results.StageResults`
raises :class:`TaskFailed` for a result it could not make.
"""

from __future__ import annotations


class WorkflowError(Exception):
    """Base class: the run cannot start as asked; nothing was computed."""


class ClusterError(WorkflowError, ValueError):
    """Inconsistent cluster options (bad address, missing TLS files) or no scheduler."""


class WorkDirBusy(WorkflowError, RuntimeError):
    """Another run holds the work directory's lock."""


class RunOptionsError(WorkflowError, ValueError):
    """Run options that do not fit the stages (an unknown ``--force`` stage, negative retries)."""


class TaskFailed(RuntimeError):
    """A result asked for could not be made: its task, or one it needs, failed or is skipped.

    Attributes:
        label: the task in words (``depth of sequence 00, frame 3``).
        why: ``Type: message`` of the stage's error, or why the task is skipped.
    """

    def __init__(self, label: str, why: str):
        self.label = label
        self.why = why
        super().__init__(f"{label}: {why}")
