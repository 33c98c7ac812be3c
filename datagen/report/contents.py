"""What the run report shows, read from a ``build-masks`` output folder through OUT's readers (:mod:`datagen.out`).

Every part is optional, so a report can be made of any folder the run left
(an interrupted run, an old layout without ``run-config.yaml``); a missing
part is shown as such on the page:

| part | from |
|---|---|
| config and hash | ``OUT/run-config.yaml`` (:mod:`datagen.out.run_config`), ``summary.json``'s ``info`` |
| per-stage tasks and times | ``OUT/run-report.json`` (the engine's, :mod:`datagen.out.report_files`) |
| frames written, failures, skips | ``OUT/summary.json`` (:mod:`datagen.out.summary`) |
| instance decisions per class and sequence | ``sequences/<seq>/aux/<frame>.json`` (:mod:`datagen.out.aux_files`) |
| preview thumbnails | ``sequences/<seq>/aux/<frame>.png``, at most :data:`MAX_THUMBNAILS` evenly spaced |
| evaluation figures | given (``datagen report --gt``), or saved in OUT (:mod:`datagen.out.evaluation_file`) |
| point-cloud preview | ``OUT/pointcloud.json`` (:mod:`datagen.out.cloud_record`): its PNG, if of this run |
| stray files | files in OUT's own folders that ``OUT/record.json`` does not list (:mod:`datagen.out.owned`) |

A file that cannot be read, or holds values of the wrong type, is listed
among the problems; the rest of the page is still made.

Stage times are the run report's only: ``summary.json`` keeps a copy of the
task seconds, but the page takes them, and their share per frame written,
from ``run-report.json``.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from datagen.out import names
from datagen.out.aux_files import aux_frames, preview_frames, read_aux
from datagen.out.cloud_record import read_cloud_record
from datagen.out.evaluation_file import evaluation_problem, saved_evaluation
from datagen.out.owned import sequences_in, stray_files
from datagen.out.record import OutputRecord
from datagen.out.report_files import read_run_report
from datagen.out.run_config import recorded_config_text
from datagen.out.summary import read_summary

MAX_THUMBNAILS = 60
DECISIONS = ("moving", "static", "undecided")


@dataclass
class ReportContents:
    """The parts of one report.

    Attributes:
        out: the output folder.
        summary: ``summary.json`` (None when absent).
        run_report: ``run-report.json`` (None when absent): status, times, and the stage statistics.
        config_text: the recorded config YAML (None when absent).
        decisions: (sequence, class) -> decision -> instance count.
        frames: sequence -> frames with an aux record.
        previews: (sequence, frame, path) of every preview, in order.
        thumbnails: the evenly spaced subset of ``previews`` shown.
        evaluation: the ``datagen evaluate`` JSON (None when there is none); evaluation_source: where it came from.
        cloud: the point-cloud record (None when none); cloud_preview: its preview PNG when it exists.
        cloud_stale: why the cloud is not of the run shown ("" when it is: the record's config hash is the run's).
        strays: files in OUT's own folders that its record does not list (kept, ignored by the commands).
        problems: parts that could not be read, with the reason.
    """

    out: Path
    summary: Optional[dict] = None
    run_report: Optional[dict] = None
    config_text: Optional[str] = None
    decisions: dict[tuple[str, str], dict[str, int]] = field(default_factory=dict)
    frames: dict[str, int] = field(default_factory=dict)
    previews: list[tuple[str, int, Path]] = field(default_factory=list)
    thumbnails: list[tuple[str, int, Path]] = field(default_factory=list)
    evaluation: Optional[dict] = None
    evaluation_source: str = ""
    cloud: Optional[dict] = None
    cloud_preview: Optional[Path] = None
    cloud_stale: str = ""
    strays: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def config_hash(self) -> Optional[str]:
        """The run's config hash (``summary.json``), None when unknown."""
        info = (self.summary or {}).get("info", {})
        value = info.get("config_hash") if isinstance(info, dict) else None
        return value if isinstance(value, str) else None

    @property
    def stages(self) -> dict[str, dict]:
        """Stage name -> the run report's statistics (tasks by outcome, ``task_s``, ``wall_s``), in stage order."""
        return (self.run_report or {}).get("stages", {})

    def task_seconds_per_frame(self, stage: str) -> Optional[float]:
        """A stage's task seconds over the frames written (None without them)."""
        frames = (self.summary or {}).get("frames")
        task_s = self.stages.get(stage, {}).get("task_s")
        return task_s / frames if frames and task_s is not None else None


def evenly_spaced(items: list, limit: int = MAX_THUMBNAILS) -> list:
    """At most ``limit`` items, evenly spaced, first and last included."""
    if len(items) <= limit:
        return list(items)
    picks = np.unique(np.round(np.linspace(0, len(items) - 1, limit)).astype(int))
    return [items[i] for i in picks]


def _decisions(contents: ReportContents, sequence: str) -> None:
    """Decision counts and previews of a sequence's aux files (strays left out: they are listed apart)."""
    strays = set(contents.strays)

    def stray(path: Path) -> bool:
        return path.relative_to(contents.out).as_posix() in strays

    for frame_id in aux_frames(contents.out, sequence):
        if stray(names.aux_json_path(contents.out, sequence, frame_id)):
            continue
        try:
            doc = read_aux(contents.out, sequence, frame_id)
        except (ValueError, FileNotFoundError) as exc:
            contents.problems.append(str(exc))
            continue
        contents.frames[sequence] = contents.frames.get(sequence, 0) + 1
        for record in doc.get("instances", []):
            counts = contents.decisions.setdefault((sequence, str(record["class"])), defaultdict(int))
            counts[str(record["decision"])] += 1
    for frame_id in preview_frames(contents.out, sequence):
        path = names.preview_path(contents.out, sequence, frame_id)
        if not stray(path):
            contents.previews.append((sequence, frame_id, path))


def read_contents(out: Path, evaluation: Optional[tuple[dict, str]] = None) -> ReportContents:
    """Everything the report shows about the run in ``out``.

    Args:
        out: the ``build-masks`` output folder.
        evaluation: figures to show and where they came from (None: the ones saved in ``out``, if any).
    """
    out = Path(out)
    contents = ReportContents(out)
    try:
        contents.summary = read_summary(out)
    except FileNotFoundError:
        pass  # shown as missing
    except ValueError as exc:
        contents.problems.append(str(exc))
    try:
        contents.run_report = read_run_report(out)
    except ValueError as exc:
        contents.problems.append(str(exc))
    if contents.run_report is not None and not isinstance(contents.run_report, dict):
        contents.problems.append(f"{names.run_report_path(out)}: not a run report (a JSON object)")
        contents.run_report = None
    contents.config_text = recorded_config_text(out)
    _strays(contents)
    for sequence in sequences_in(out):
        _decisions(contents, sequence)
    contents.thumbnails = evenly_spaced(contents.previews)
    if evaluation is not None:
        contents.evaluation, contents.evaluation_source = evaluation
    else:
        contents.evaluation, source = saved_evaluation(out)
        contents.evaluation_source = f"saved in {Path(source).name}" if source else ""
        contents.problems += [p for p in [evaluation_problem(out)] if p]
    _cloud(contents)
    return contents


def _cloud(contents: ReportContents) -> None:
    """The point-cloud record, its preview, and whether it is of the run shown (a damaged record is a problem)."""
    try:
        contents.cloud = read_cloud_record(contents.out)
    except ValueError as exc:
        contents.problems.append(str(exc))
        return
    if not contents.cloud:
        return
    made_by, shown = contents.cloud.get("config_hash"), contents.config_hash
    if made_by != shown:
        contents.cloud_stale = (
            f"made from the run of config {made_by}, not the run shown (config {shown or 'unknown'}): "
            "run datagen pointcloud again for this run"
        )
    preview = contents.cloud.get("preview")
    if isinstance(preview, str) and Path(preview).is_file():
        contents.cloud_preview = Path(preview)


def _strays(contents: ReportContents) -> None:
    """Files in OUT's own folders that the record does not list (none are listed without a usable record)."""
    record = OutputRecord.load(contents.out)
    if record.problem:
        contents.problems.append(record.problem)
    elif record.files:
        contents.strays = stray_files(contents.out, record.files)
