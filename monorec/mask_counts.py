"""Mask precision, recall, IoU and accuracy from pixel counts: the one definition every evaluation uses.

``monorec evaluate`` (:mod:`monorec.evaluation`), the training metrics
(:func:`monorec.metrics.mask_metrics`) and ``datagen evaluate`` count true and
false positives and negatives their own way (tensors of a batch, masks of a
run) and turn the counts into figures here. No torch: ``datagen evaluate``
does not load it for this.
"""

from __future__ import annotations

from typing import Optional

MASK_METRICS = ("precision", "recall", "iou", "accuracy")


def mask_figures(tp: int, fp: int, fn: int, tn: Optional[int] = None) -> dict[str, float]:
    """``precision`` TP/(TP+FP), ``recall`` TP/(TP+FN), ``iou`` TP/(TP+FP+FN), ``accuracy`` (TP+TN)/N.

    An empty denominator gives 1.0 when prediction and target are both empty
    (nothing to find, nothing found), else 0.0.

    Args:
        tp: true positives (pixels).
        fp: false positives.
        fn: false negatives.
        tn: true negatives; None leaves ``accuracy`` out.

    Returns:
        The figures, in the order of :data:`MASK_METRICS`.
    """
    both_empty = float(tp + fp + fn == 0)

    def ratio(num: int, den: int) -> float:
        return num / den if den else both_empty

    figures = {"precision": ratio(tp, tp + fp), "recall": ratio(tp, tp + fn), "iou": ratio(tp, tp + fp + fn)}
    if tn is not None:
        figures["accuracy"] = ratio(tp + tn, tp + tn + fp + fn)
    return figures
