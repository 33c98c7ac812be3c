"""Masks against ground truth: pixel precision/recall/IoU, instance recall, parked rejection.

Ground truth is the layout ``datagen synth`` writes (docs/evaluation.md, GT
format ``monorec-datagen-gt`` version 1), which users can also write for
their own data:

```
GT/gt/<seq>/moving/<frame:06d>.npy       (H, W) bool, pixels of moving objects
GT/gt/<seq>/instances.json               {"format", "version", "instances": [{"value", "state", ...}]}
GT/sequences/<seq>/instances/<frame:06d>.png   uint16 instance labels (value = class_id*1000 + id)
```

Predictions are a ``build-masks`` output (``PRED/sequences/<seq>/mvobj_mask``).
Only frames with both a prediction and a GT mask are evaluated. GT at
another resolution than the prediction is brought to it with the readers'
crop and nearest-neighbour resize (as ``build-masks`` reads instance PNGs).

Figures, pooled over the evaluated frames (per sequence and overall):

* pixel precision TP/(TP+FP), recall TP/(TP+FN), IoU TP/(TP+FP+FN), with the
  conventions of :func:`monorec.metrics.mask_metrics` (an empty denominator
  gives 1 when prediction and GT are both empty, else 0);
* instance recall: share of *moving* instance-frames (an instance visible in
  a frame) with at least ``FOUND_COVERAGE`` (50%) of their pixels predicted;
* parked rejection: share of *parked* instance-frames with at least
  ``REJECTED_UNCOVERED`` (90%) of their pixels not predicted.

``min_pixels`` (default 1: every visible instance-frame) leaves out smaller
instance-frames from the two instance figures; the report always gives the
figures for every instance-frame too.

Undecided instance-frames (issue 26): where the prediction has its
per-instance decisions (``aux/<frame>.json``), the instance-frames it left
*undecided* (not in the mask, no ratio anywhere) are counted, and how many of
them the ground truth calls moving or parked. A decision record is the GT
instance of its frame whose label value equals its ``id`` and whose pixel
count (at the prediction's size) equals its ``pixels``: true for the
``files`` instance backend reading the GT's own instance PNGs; records of
another instance source (Mask R-CNN's ids 1..N) count as without a GT
instance. Their size limit is the record's ``pixels``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np
from PIL import Image

from datagen.out import aux_files, mask_files, names
from datagen.readers.crop_resize import compute_crop_box, crop_resize_labels
from monorec import mask_figures

GT_FORMAT = "monorec-datagen-gt"
GT_VERSIONS = (1,)
EVALUATION_SCHEMA_VERSION = 1
FOUND_COVERAGE = 0.5  # a moving instance-frame is found when >= 50% of it is predicted
REJECTED_UNCOVERED = 0.9  # a parked instance-frame is rejected when >= 90% of it is not
MOVING_STATE, PARKED_STATE = "moving", "parked"
UNDECIDED = "undecided"  # the decision of aux/<frame>.json an undecided instance has


class GroundTruthError(ValueError):
    """The ground truth or the prediction folder is missing or malformed (exit code 2)."""


@dataclass
class Counts:
    """Pooled counts of some frames.

    Attributes:
        frames: frames evaluated.
        tp, fp, fn, tn: pixels.
        moving, moving_found: moving instance-frames (with >= min_pixels pixels) and those found.
        parked, parked_rejected: parked instance-frames and those rejected.
        moving_all, moving_found_all, parked_all, parked_rejected_all: the
            same without the size limit.
        decision_frames: frames whose per-instance decisions were read (the
            counts below cover these only).
        instances, undecided: the prediction's instance-frames (with >=
            min_pixels pixels) and those it left undecided.
        undecided_moving, undecided_parked: undecided ones the GT calls
            moving / parked (the rest have no GT instance, module docstring).
        instances_all, undecided_all, undecided_moving_all,
            undecided_parked_all: the same without the size limit.
    """

    frames: int = 0
    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0
    moving: int = 0
    moving_found: int = 0
    parked: int = 0
    parked_rejected: int = 0
    moving_all: int = 0
    moving_found_all: int = 0
    parked_all: int = 0
    parked_rejected_all: int = 0
    decision_frames: int = 0
    instances: int = 0
    undecided: int = 0
    undecided_moving: int = 0
    undecided_parked: int = 0
    instances_all: int = 0
    undecided_all: int = 0
    undecided_moving_all: int = 0
    undecided_parked_all: int = 0

    def add(self, other: "Counts") -> None:
        """Add ``other``'s counts to these, field by field."""
        for name in self.__dataclass_fields__:
            setattr(self, name, getattr(self, name) + getattr(other, name))

    def figures(self) -> dict[str, Optional[float]]:
        """precision, recall, iou, instance_recall, parked_rejection, undecided_share (+ ``_all`` variants).

        ``undecided_share``: undecided instance-frames over the prediction's
        instance-frames (of the frames with decisions). None = nothing to count.
        """

        def share(num: int, den: int) -> Optional[float]:
            return num / den if den else None

        return {
            **mask_figures(self.tp, self.fp, self.fn),
            "instance_recall": share(self.moving_found, self.moving),
            "parked_rejection": share(self.parked_rejected, self.parked),
            "instance_recall_all": share(self.moving_found_all, self.moving_all),
            "parked_rejection_all": share(self.parked_rejected_all, self.parked_all),
            "undecided_share": share(self.undecided, self.instances),
            "undecided_share_all": share(self.undecided_all, self.instances_all),
        }


def frame_counts(
    pred: np.ndarray,
    gt: np.ndarray,
    labels: np.ndarray,
    states: dict[int, str],
    min_pixels: int = 1,
    decisions: Optional[Sequence[Mapping]] = None,
) -> Counts:
    """Counts of one frame.

    Args:
        pred: (H, W) bool predicted mask.
        gt: (H, W) bool GT moving pixels.
        labels: (H, W) integer instance labels (0 background).
        states: label value -> ``"moving"`` or ``"parked"`` (other labels are ignored).
        min_pixels: instance-frames smaller than this are left out of ``moving``/``parked``.
        decisions: the prediction's per-instance records of the frame (``id``,
            ``pixels``, ``decision`` of ``aux/<frame>.json``), None when it has none.
    """
    if pred.shape != gt.shape or labels.shape != gt.shape:
        raise GroundTruthError(f"shapes differ: prediction {pred.shape}, GT {gt.shape}, labels {labels.shape}")
    c = Counts(frames=1)
    c.tp = int(np.count_nonzero(pred & gt))
    c.fp = int(np.count_nonzero(pred & ~gt))
    c.fn = int(np.count_nonzero(~pred & gt))
    c.tn = int(gt.size - c.tp - c.fp - c.fn)
    flat = labels.reshape(-1)
    values, inverse = np.unique(flat, return_inverse=True)
    pixels = np.bincount(inverse, minlength=len(values))
    covered = np.bincount(inverse, weights=pred.reshape(-1).astype(np.float64), minlength=len(values))
    for v, n, k in zip(values.tolist(), pixels.tolist(), covered.tolist()):
        state = states.get(int(v))
        if state is None or v == 0:
            continue
        big = n >= min_pixels
        if state == MOVING_STATE:
            found = k >= FOUND_COVERAGE * n
            c.moving_all += 1
            c.moving_found_all += found
            c.moving += big
            c.moving_found += big and found
        elif state == PARKED_STATE:
            rejected = (n - k) >= REJECTED_UNCOVERED * n
            c.parked_all += 1
            c.parked_rejected_all += rejected
            c.parked += big
            c.parked_rejected += big and rejected
    if decisions is not None:
        _count_decisions(c, decisions, dict(zip(values.tolist(), pixels.tolist())), states, min_pixels)
    return c


def _count_decisions(
    c: Counts, decisions: Sequence[Mapping], gt_pixels: dict[int, int], states: dict[int, str], min_pixels: int
) -> None:
    """Add one frame's decision records to ``c`` (module docstring: which GT instance a record is)."""
    c.decision_frames += 1
    for record in decisions:
        n = int(record["pixels"])
        big = n >= min_pixels
        c.instances_all += 1
        c.instances += big
        if record["decision"] != UNDECIDED:
            continue
        value = int(record["id"])
        state = states.get(value) if value != 0 and gt_pixels.get(value) == n else None
        c.undecided_all += 1
        c.undecided += big
        if state == MOVING_STATE:
            c.undecided_moving_all += 1
            c.undecided_moving += big
        elif state == PARKED_STATE:
            c.undecided_parked_all += 1
            c.undecided_parked += big


# ------------------------------------------------------------------- reading


def read_states(gt_root: Path, sequence: str) -> dict[int, str]:
    """Label value -> state from ``gt/<seq>/instances.json`` (format and version checked)."""
    path = Path(gt_root) / "gt" / sequence / "instances.json"
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise GroundTruthError(f"{path}: GT instance table not found") from None
    except json.JSONDecodeError as exc:
        raise GroundTruthError(f"{path}: not valid JSON: {exc}") from None
    if doc.get("format") != GT_FORMAT or doc.get("version") not in GT_VERSIONS:
        raise GroundTruthError(
            f"{path}: expected format {GT_FORMAT!r} version {list(GT_VERSIONS)}, "
            f"got {doc.get('format')!r} version {doc.get('version')!r} (docs/evaluation.md)"
        )
    try:
        return {int(r["value"]): str(r["state"]) for r in doc["instances"]}
    except (KeyError, TypeError, ValueError) as exc:
        raise GroundTruthError(f"{path}: every instance needs 'value' and 'state': {exc}") from None


def gt_frames(gt_root: Path, sequence: str) -> dict[int, Path]:
    """Frame id -> GT moving mask file."""
    folder = Path(gt_root) / "gt" / sequence / "moving"
    if not folder.is_dir():
        raise GroundTruthError(f"{folder}: GT moving masks not found")
    return {int(p.stem): p for p in sorted(folder.glob("*.npy")) if p.stem.isdigit()}


def _to_size(array: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    if array.shape == tuple(hw):
        return array
    return crop_resize_labels(array, compute_crop_box(array.shape, hw), hw)


def read_labels(gt_root: Path, sequence: str, frame_id: int, hw: tuple[int, int]) -> np.ndarray:
    """(H, W) int64 instance labels at the prediction size."""
    path = Path(gt_root) / "sequences" / sequence / "instances" / f"{frame_id:06d}.png"
    try:
        with Image.open(path) as img:
            labels = np.asarray(img).astype(np.int64)
    except FileNotFoundError:
        raise GroundTruthError(f"{path}: GT instance PNG not found") from None
    return _to_size(labels, hw)


def read_decisions(pred_root: Path, sequence: str, frame_id: int) -> Optional[list[dict]]:
    """The per-instance records of a predicted frame (``aux/<frame>.json``), None when it has none.

    Raises:
        GroundTruthError: the file exists but is not an aux record (or a record lacks ``id``, ``pixels``, ``decision``).
    """
    if not names.aux_json_path(pred_root, sequence, frame_id).is_file():
        return None
    try:
        records = aux_files.read_aux(pred_root, sequence, frame_id)["instances"]
        return [{"id": int(r["id"]), "pixels": int(r["pixels"]), "decision": str(r["decision"])} for r in records]
    except (ValueError, KeyError, TypeError) as exc:
        raise GroundTruthError(f"sequence {sequence} frame {frame_id}: unreadable decisions: {exc}") from None


# ------------------------------------------------------------------ evaluate


@dataclass
class MaskEvaluation:
    """Figures per sequence and overall.

    Attributes:
        sequences: sequence -> pooled counts.
        missing: sequence -> GT frames without a predicted mask (not evaluated).
        min_pixels: the instance size limit.
    """

    sequences: dict[str, Counts] = field(default_factory=dict)
    missing: dict[str, list[int]] = field(default_factory=dict)
    min_pixels: int = 1

    @property
    def overall(self) -> Counts:
        """The counts pooled over all sequences."""
        total = Counts()
        for c in self.sequences.values():
            total.add(c)
        return total

    def to_json(self) -> dict:
        """The figures and counts per sequence and overall, as the versioned JSON document (docs/evaluation.md)."""

        def block(c: Counts) -> dict:
            return {"figures": c.figures(), "counts": asdict(c)}

        return {
            "schema_version": EVALUATION_SCHEMA_VERSION,
            "gt_format": GT_FORMAT,
            "found_coverage": FOUND_COVERAGE,
            "rejected_uncovered": REJECTED_UNCOVERED,
            "min_pixels": self.min_pixels,
            "sequences": {
                s: {**block(c), "missing_frames": self.missing.get(s, [])} for s, c in self.sequences.items()
            },
            "overall": block(self.overall),
        }


def evaluate_masks(
    pred_root: Path, gt_root: Path, sequences: Optional[Sequence[str]] = None, min_pixels: int = 1
) -> MaskEvaluation:
    """Evaluate a ``build-masks`` output against ground truth.

    Args:
        pred_root: the ``--out`` folder of build-masks.
        gt_root: the GT root (``datagen synth``'s ``--out``).
        sequences: sequences to evaluate; None = every sequence of the prediction.
        min_pixels: instance-frames smaller than this are left out of the
            instance figures (they are still in the ``_all`` figures).

    Raises:
        GroundTruthError: missing or malformed inputs, or no frame in common.
    """
    if min_pixels < 1:
        raise GroundTruthError(f"min_pixels must be >= 1, got {min_pixels}")
    pred_root, gt_root = Path(pred_root), Path(gt_root)
    if sequences is None:
        folder = names.sequences_dir(pred_root)
        sequences = sorted(p.name for p in folder.iterdir() if (p / names.MASK_DIR).is_dir()) if folder.is_dir() else []
    if not sequences:
        raise GroundTruthError(
            f"{pred_root}: no predicted masks (expected {names.SEQUENCES_DIR}/<seq>/{names.MASK_DIR}/*.npy)"
        )
    result = MaskEvaluation(min_pixels=min_pixels)
    for seq in sequences:
        predicted = mask_files.list_masks(pred_root, seq)
        if not predicted:
            raise GroundTruthError(f"{names.mask_dir(pred_root, seq)}: no predicted masks")
        truth = gt_frames(gt_root, seq)
        states = read_states(gt_root, seq)
        counts = Counts()
        for frame_id in sorted(set(predicted) & set(truth)):
            pred = mask_files.load_mask_file(predicted[frame_id])
            gt = _to_size(np.load(truth[frame_id], allow_pickle=False).astype(bool), pred.shape)
            labels = read_labels(gt_root, seq, frame_id, pred.shape)
            decisions = read_decisions(pred_root, seq, frame_id)
            counts.add(frame_counts(pred, gt, labels, states, min_pixels, decisions))
        if counts.frames == 0:
            raise GroundTruthError(f"sequence {seq}: no frame has both a predicted and a GT mask")
        result.sequences[seq] = counts
        result.missing[seq] = sorted(set(truth) - set(predicted))
    return result


# -------------------------------------------------------------------- table


def _fmt(v: Optional[float]) -> str:
    return "   -" if v is None else f"{v:.3f}"


def format_table(result: MaskEvaluation) -> str:
    """Per-sequence and overall figures as a text table."""
    size = f" (>= {result.min_pixels} px)" if result.min_pixels > 1 else ""
    head = (
        f"{'sequence':<10} {'frames':>6} {'precision':>9} {'recall':>7} {'IoU':>6} "
        f"{'inst.recall' + size:>{11 + len(size)}} {'parked rej.' + size:>{11 + len(size)}}"
    )
    if size:
        head += f" {'inst.recall (all)':>17} {'parked rej. (all)':>17}"
    lines = [head, "-" * len(head)]
    rows = list(result.sequences.items()) + [("overall", result.overall)]
    for name, c in rows:
        f = c.figures()
        line = (
            f"{name:<10} {c.frames:>6} {_fmt(f['precision']):>9} {_fmt(f['recall']):>7} {_fmt(f['iou']):>6} "
            f"{_fmt(f['instance_recall']):>{11 + len(size)}} {_fmt(f['parked_rejection']):>{11 + len(size)}}"
        )
        if size:
            line += f" {_fmt(f['instance_recall_all']):>17} {_fmt(f['parked_rejection_all']):>17}"
        lines.append(line)
    o = result.overall
    lines.append(
        f"instance-frames: {o.moving} moving ({o.moving_found} found), {o.parked} parked ({o.parked_rejected} rejected)"
        + (f"; all sizes: {o.moving_all} moving, {o.parked_all} parked" if size else "")
    )
    lines.append(undecided_line(o, size))
    for seq, frames in result.missing.items():
        if frames:
            lines.append(f"sequence {seq}: {len(frames)} GT frame(s) without a predicted mask were not evaluated")
    return "\n".join(lines)


def undecided_line(c: Counts, size: str = "") -> str:
    """One line on the undecided instance-frames of ``c`` (``size``: the size limit's label, empty for none)."""
    if not c.decision_frames:
        return "undecided instance-frames: no per-instance decisions (aux/<frame>.json) in the prediction"
    share = c.figures()["undecided_share"]
    line = (
        f"undecided instance-frames{size}: {c.undecided} of {c.instances}"
        + ("" if share is None else f" ({100 * share:.0f}%)")
        + f", GT moving {c.undecided_moving}, parked {c.undecided_parked}, "
        f"no GT instance {c.undecided - c.undecided_moving - c.undecided_parked}"
    )
    if size:
        line += f"; all sizes: {c.undecided_all} of {c.instances_all}, GT moving {c.undecided_moving_all}"
    if c.decision_frames < c.frames:
        line += f" ({c.decision_frames} of {c.frames} frames have decisions)"
    return line
