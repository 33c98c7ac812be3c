"""The mask figures of ``datagen evaluate`` as a file: ``OUT/evaluation.json``, or wherever ``--json`` puts them.

``datagen report --gt`` (and ``datagen demo``) save the figures
(:meth:`datagen.masks.evaluation.MaskEvaluation.to_json`) as
``OUT/evaluation.json`` so that later reports show them; a report also finds
figures that ``datagen evaluate --json`` saved anywhere in OUT.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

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

    Documents that are not valid figures (:func:`evaluation_problem` says why
    for ``evaluation.json``) are passed over.

    Returns:
        The document and its path, or ``(None, "")`` when there is none.
    """
    candidates = [evaluation_path(out)] + sorted(p for p in Path(out).glob("*.json") if p.name != EVALUATION_NAME)
    for path in candidates:
        doc = _read(path)
        if isinstance(doc, dict) and doc.get("gt_format") == GT_FORMAT and "overall" in doc and not _damage(doc):
            return doc, str(path)
    return None, ""


def evaluation_problem(out: Path) -> Optional[str]:
    """Why ``OUT/evaluation.json`` cannot be shown (None: it is fine, or there is none).

    A damaged file is reported, never fatal: the report says so and the next
    ``datagen report --gt`` rewrites it.
    """
    path = evaluation_path(out)
    if not path.is_file():
        return None
    doc = _read(path)
    if doc is None:
        return f"{path}: not valid JSON (rewritten by the next datagen report --gt)"
    if not isinstance(doc, dict) or doc.get("gt_format") != GT_FORMAT or "overall" not in doc:
        return f"{path}: not the figures of datagen evaluate ({GT_FORMAT})"
    damage = _damage(doc)
    return f"{path}: {damage} (rewritten by the next datagen report --gt)" if damage else None


def _read(path: Path) -> Any:
    """The JSON document at ``path``; None when it is missing, unreadable or not JSON."""
    try:
        return json.loads(path.read_bytes())
    except (OSError, ValueError):  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        return None


def _damage(doc: dict) -> str:
    """What in a figures document has the wrong type ("" when nothing): the report formats every figure."""
    blocks = {"overall": doc.get("overall")}
    sequences = doc.get("sequences", {})
    if not isinstance(sequences, dict):
        return "sequences is not a mapping"
    blocks.update(sequences)
    for name, block in blocks.items():
        if not isinstance(block, dict) or not isinstance(block.get("figures"), dict):
            return f"{name}: no figures"
        counts = block.get("counts")
        if not isinstance(counts, dict) or not _is_int(counts.get("frames")):
            return f"{name}: counts.frames is not a number"
        for key, value in block["figures"].items():
            if value is not None and (not isinstance(value, (int, float)) or isinstance(value, bool)):
                return f"{name}: figure {key} is {value!r}, not a number"
    if not _is_int(doc.get("min_pixels", 1)):
        return "min_pixels is not a number"
    return ""


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)
