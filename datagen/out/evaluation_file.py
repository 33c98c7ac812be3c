"""The mask figures of ``datagen evaluate`` as a file: ``OUT/evaluation.json``, or wherever ``--json`` puts them.

``datagen report --gt`` (and ``datagen demo``) save the figures
(:meth:`datagen.masks.evaluation.MaskEvaluation.to_json`) as
``OUT/evaluation.json`` so that later reports show them; a report also finds
figures that ``datagen evaluate --json`` saved anywhere in OUT.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

from base import write_text_atomic
from datagen.masks.evaluation import GT_FORMAT
from datagen.out.json_text import canonical_json
from datagen.out.names import EVALUATION_NAME, evaluation_path


def write_evaluation(path: Path, evaluation: dict) -> Path:
    """Write the figures as deterministic JSON at ``path`` (atomically)."""
    return write_text_atomic(Path(path), canonical_json(evaluation))


def save_evaluation(out: Path, evaluation: dict) -> Path:
    """Save the figures as ``OUT/evaluation.json`` for the report."""
    return write_evaluation(evaluation_path(out), evaluation)


def saved_evaluation(out: Path) -> tuple[Optional[dict], str]:
    """A ``datagen evaluate`` JSON saved in ``out`` (``evaluation.json`` first, then any ``*.json`` of that format).

    Returns:
        The document and its path, or ``(None, "")`` when there is none.
    """
    candidates = [evaluation_path(out)] + sorted(p for p in Path(out).glob("*.json") if p.name != EVALUATION_NAME)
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
