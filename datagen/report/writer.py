"""``OUT/report.html`` made: read OUT (:mod:`datagen.report.contents`), render (:mod:`datagen.report.html_page`),
write (:func:`datagen.out.report_files.write_report_page`). The commands call these.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from datagen.config import PipelineConfig
from datagen.masks.evaluation import evaluate_masks
from datagen.out.evaluation_file import save_evaluation
from datagen.out.report_files import write_report_page
from datagen.out.run_config import record_config
from datagen.report.contents import read_contents
from datagen.report.html_page import render_page


def write_report(out: Path, gt: Optional[Path] = None) -> Path:
    """Write ``OUT/report.html`` and return its path.

    Args:
        out: the ``build-masks`` output folder.
        gt: a ground-truth root: the masks are evaluated against it first and
            the figures saved as ``OUT/evaluation.json`` (later reports show them).

    Raises:
        datagen.masks.evaluation.GroundTruthError: ``gt`` is given but unusable.
    """
    evaluation = None
    if gt is not None:
        figures = evaluate_masks(Path(out), Path(gt)).to_json()
        saved = save_evaluation(out, figures)
        evaluation = (figures, f"datagen evaluate against {gt} (saved as {saved.name})")
    return write_report_page(out, render_page(read_contents(out, evaluation)))


def finish_run(out: Path, config: PipelineConfig) -> Path:
    """What ``build-masks`` writes at the end of every run: ``OUT/run-config.yaml``, then ``OUT/report.html``."""
    record_config(out, config)
    return write_report(out)
