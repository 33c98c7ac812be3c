"""Keeping ``OUT/record.json`` true over one ``build-masks`` run (the engine's run hooks).

* **check** (while the graph is built): a cached export or index task is
  current only when OUT holds what its result lists
  (:class:`datagen.out.record.RecordCheck`); otherwise it runs again.
* **prepare** (before any task runs): the files of the output tasks about to
  run are marked ``rewriting`` and the old ``summary.json`` is removed, then
  the record is saved. A run that dies from here on leaves a record that
  makes the next run rewrite them, and no summary that says ok.
* **finish** (every task has ended, partial results still readable): each
  output task's entries are replaced by what its result lists (``partial``
  when it ran without a failed input); the files of planned output tasks
  that failed or were skipped, and files a task no longer writes, are
  deleted from OUT; files in OUT's own folders that the record does not
  list are kept and named (:attr:`OutputBook.strays`). The caller then
  writes the summary (:meth:`OutputBook.save_summary`), which saves the record.

All of it runs in the command's process, while it holds OUT's lock.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

from datagen.masks.export import OUTPUT_STAGES, result_files
from datagen.masks.stage_results import load_json
from datagen.out.names import PathLike, summary_path
from datagen.out.owned import is_own_file, stray_files
from datagen.out.record import PARTIAL, WRITTEN, OutputRecord, RecordCheck, relative_name, write_files
from datagen.out.summary import RunSummary, summary_bytes
from workflows import RunReport

SUMMARY_OWNER = ("summary", None, None)
REPORT_OWNER = ("report", None, None)  # OUT/run-config.yaml and OUT/report.html, rewritten by every run


class OutputBook:
    """The record of one output folder over one run.

    Args:
        out: the output folder.
        config_hash: this run's config hash.
        verify: compare every recorded file's SHA-256 with OUT (``--verify``), not only sizes.
    """

    def __init__(self, out: PathLike, config_hash: str, verify: bool = False):
        self.out = Path(out)
        self.config_hash = config_hash
        self.record = OutputRecord.load(out)
        self.check = RecordCheck(self.record, config_hash, OUTPUT_STAGES, verify)
        self.results: dict[tuple, dict] = {}  # (stage, sequence, frame) -> result of the output tasks that ended well
        self.removed: list[str] = []  # files deleted from OUT by finish
        self.strays: list[str] = []  # files in OUT's own folders the record does not list (kept), after finish

    def prepare(self, to_compute: Iterable[Any]) -> None:
        """Mark the files of the output tasks about to run, drop the old summary, save the record.

        Args:
            to_compute: the ids (``stage``, ``sequence``, ``frame``) of the tasks the engine is about to compute.
        """
        owners = [(t.stage, t.sequence, t.frame) for t in to_compute if t.stage in OUTPUT_STAGES]
        self.record.mark_rewriting(owners)
        summary_path(self.out).unlink(missing_ok=True)
        self.record.drop(SUMMARY_OWNER)
        self.record.problem = ""  # from now on this run's record is the truth
        self.record.config_hash = self.config_hash
        self.record.save()

    def finish(self, report: RunReport) -> None:
        """Put every output task's files in the record; delete what no task of this run stands for.

        Afterwards :attr:`results` holds the result of every output task whose
        files OUT now holds: those that ran or were cached in the graph, and
        the cached ones the check found current (the engine leaves a cached
        export out of the graph when nothing downstream of it runs).
        """
        self.results = dict(self.check.current)
        for o in report.outcomes:
            if o.id.stage not in OUTPUT_STAGES:
                continue
            owner = (o.id.stage, o.id.sequence, o.id.frame)
            result = o.read_result(load_json)  # None: not written (the next run redoes it)
            if result is None:
                self.results.pop(owner, None)
                self._remove(self.record.drop(owner))
                continue
            self.results[owner] = result
            self._remove(
                self.record.put(owner, result_files(result), self.config_hash, PARTIAL if o.partial else WRITTEN)
            )
        self.strays = stray_files(self.out, self.record.files)

    def save_summary(self, summary: RunSummary) -> Path:
        """Write ``OUT/summary.json``, record it, and save the record (the run's last write)."""
        path = summary_path(self.out)
        entries = write_files(self.out, {path: summary_bytes(summary)})
        self.record.put(SUMMARY_OWNER, entries, self.config_hash)
        self.record.save()
        return path

    def summary_name(self) -> str:
        """``summary.json``, as the record names it."""
        return relative_name(self.out, summary_path(self.out))

    def _remove(self, names: list[str]) -> None:
        own = [name for name in names if is_own_file(name)]  # a record naming a user's file never deletes it
        self.record.remove_files(own)
        self.removed.extend(own)
