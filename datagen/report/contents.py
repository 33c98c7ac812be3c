"""What the run report shows, read from a ``build-masks`` output folder.

Every part is optional, so a report can be made of any folder the run left
(an interrupted run, an old layout without ``run-config.yaml``); a missing
part is shown as such on the page:

| part | from |
|---|---|
| config and hash | ``OUT/run-config.yaml`` (:mod:`datagen.masks.run_config`), ``summary.json``'s ``info`` |
| per-stage tasks and times | ``OUT/run-report.json`` (:mod:`workflows.report`), ``summary.json`` |
| instance decisions per class and sequence | ``sequences/<seq>/aux/<frame>.json`` |
| preview thumbnails | ``sequences/<seq>/aux/<frame>.png``, at most :data:`MAX_THUMBNAILS` evenly spaced |
| evaluation figures | ``datagen evaluate`` against ``--gt`` (saved as ``OUT/evaluation.json``), or one saved in OUT |
| point-cloud preview | ``OUT/pointcloud.json`` (:mod:`datagen.cloud.record`) naming a preview PNG that exists |
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from base import write_text_atomic
from datagen.cloud.record import read_record
from datagen.masks import outputs
from datagen.masks.evaluation import GT_FORMAT, evaluate_masks
from datagen.masks.run_config import run_config_path
from datagen.masks.summary import read_summary
from workflows import REPORT_NAME

MAX_THUMBNAILS = 60
EVALUATION_NAME = "evaluation.json"  # where `datagen report --gt` saves the figures
DECISIONS = ("moving", "static", "undecided")


@dataclass
class ReportContents:
    """The parts of one report.

    Attributes:
        out: the output folder.
        summary: ``summary.json`` (None when absent).
        run_report: ``run-report.json`` (None when absent).
        config_text: the recorded config YAML (None when absent).
        decisions: (sequence, class) -> decision -> instance count.
        frames: sequence -> frames with an aux record.
        previews: (sequence, frame, path) of every preview, in order.
        thumbnails: the evenly spaced subset of ``previews`` shown.
        evaluation: the ``datagen evaluate`` JSON (None when there is none); evaluation_source: where it came from.
        cloud: the point-cloud record (None when none); cloud_preview: its preview PNG when it exists.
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
    problems: list[str] = field(default_factory=list)

    @property
    def config_hash(self) -> Optional[str]:
        """The run's config hash (``summary.json``), None when unknown."""
        info = (self.summary or {}).get("info", {})
        return info.get("config_hash")


def sequences_of(out: Path) -> list[str]:
    """The sequences that have a folder under ``OUT/sequences``."""
    folder = Path(out) / outputs.SEQUENCES_DIR
    return sorted(p.name for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []


def evenly_spaced(items: list, limit: int = MAX_THUMBNAILS) -> list:
    """At most ``limit`` items, evenly spaced, first and last included."""
    if len(items) <= limit:
        return list(items)
    picks = np.unique(np.round(np.linspace(0, len(items) - 1, limit)).astype(int))
    return [items[i] for i in picks]


def _decisions(contents: ReportContents, sequence: str) -> None:
    folder = outputs.sequence_dir(contents.out, sequence) / outputs.AUX_DIR
    frames = sorted(int(p.stem) for p in folder.glob("*.json") if p.stem.isdigit()) if folder.is_dir() else []
    for frame_id in frames:
        try:
            doc = outputs.read_aux(contents.out, sequence, frame_id)
        except (ValueError, FileNotFoundError) as exc:
            contents.problems.append(str(exc))
            continue
        contents.frames[sequence] = contents.frames.get(sequence, 0) + 1
        for record in doc.get("instances", []):
            counts = contents.decisions.setdefault((sequence, str(record["class"])), defaultdict(int))
            counts[str(record["decision"])] += 1
    for frame_id in sorted(int(p.stem) for p in folder.glob("*.png") if p.stem.isdigit()) if folder.is_dir() else []:
        contents.previews.append((sequence, frame_id, outputs.preview_path(contents.out, sequence, frame_id)))


def saved_evaluation(out: Path) -> tuple[Optional[dict], str]:
    """A ``datagen evaluate`` JSON saved in ``out`` (``evaluation.json`` first, then any ``*.json`` of that format)."""
    candidates = [Path(out) / EVALUATION_NAME] + sorted(
        p for p in Path(out).glob("*.json") if p.name != EVALUATION_NAME
    )
    for path in candidates:
        if not path.is_file():
            continue
        try:
            doc = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            continue
        if isinstance(doc, dict) and doc.get("gt_format") == GT_FORMAT and "overall" in doc:
            return doc, str(path)
    return None, ""


def save_evaluation(out: Path, evaluation: dict) -> Path:
    """Save ``datagen evaluate`` figures (:meth:`MaskEvaluation.to_json`) as ``OUT/evaluation.json`` for the report."""
    return write_text_atomic(Path(out) / EVALUATION_NAME, outputs.canonical_json(evaluation))


def read_contents(out: Path, gt: Optional[Path] = None) -> ReportContents:
    """Everything the report shows about the run in ``out``.

    Args:
        out: the ``build-masks`` output folder.
        gt: a ground-truth root: the masks are evaluated against it and the
            figures saved as ``OUT/evaluation.json``.

    Raises:
        datagen.masks.evaluation.GroundTruthError: ``gt`` is given but unusable.
    """
    out = Path(out)
    contents = ReportContents(out)
    try:
        contents.summary = read_summary(out)
    except FileNotFoundError:
        pass  # shown as missing
    except ValueError as exc:
        contents.problems.append(str(exc))
    report_path = out / REPORT_NAME
    if report_path.is_file():
        try:
            contents.run_report = json.loads(report_path.read_text())
        except json.JSONDecodeError as exc:
            contents.problems.append(f"{report_path}: not valid JSON: {exc}")
    if run_config_path(out).is_file():
        contents.config_text = run_config_path(out).read_text()
    for sequence in sequences_of(out):
        _decisions(contents, sequence)
    contents.thumbnails = evenly_spaced(contents.previews)
    if gt is not None:
        result = evaluate_masks(out, Path(gt))
        contents.evaluation = result.to_json()
        saved = save_evaluation(out, contents.evaluation)
        contents.evaluation_source = f"datagen evaluate against {gt} (saved as {saved.name})"
    else:
        contents.evaluation, source = saved_evaluation(out)
        contents.evaluation_source = f"saved in {Path(source).name}" if source else ""
    contents.cloud = read_record(out)
    if contents.cloud and contents.cloud.get("preview") and Path(contents.cloud["preview"]).is_file():
        contents.cloud_preview = Path(contents.cloud["preview"])
    return contents
