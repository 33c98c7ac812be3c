"""The masks step of ``datagen demo``: build-masks on the fresh sequence, then evaluate it."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from datagen.masks.evaluation import evaluate_masks
from datagen.out import names
from datagen.out.evaluation_file import save_evaluation
from datagen.report.writer import write_report

# Figures are printed for instance-frames of at least this many pixels (as the
# acceptance test, docs/mask-rule.md) and for every size.
DEMO_MIN_PIXELS = 256


def run_step(step: int, dataset: Path, out: Path, config: Path, overrides: Sequence[str], sequence: str) -> Path:
    """Print one demo block: masks under ``out/masks`` and their figures; returns the masks folder.

    Raises:
        CommandError: build-masks failed (its messages are already printed).
    """
    from base import CommandError
    from datagen.cli import build_masks, build_parser

    masks = out / "masks"
    print(f"[{step}] masks: build-masks --config {config} (in this process)")
    argv = [
        "build-masks",
        "--config",
        str(config),
        "--dataset",
        str(dataset),
        "--sequences",
        sequence,
        "--out",
        str(masks),
        "--workers",
        "0",
    ]
    # No --force needed after a new render into the same folder: cache keys
    # follow the size and mtime of the files each stage reads.
    for item in overrides:
        argv += ["--set", item]
    code = build_masks.run(build_parser().parse_args(argv))
    if code != 0:
        raise CommandError(f"build-masks failed (exit code {code}); see {names.summary_path(masks)}")
    print(f"    masks:    {names.mask_dir(masks, sequence)} (+ {names.index_mask_path(masks, sequence)})")
    print(f"    previews: {names.aux_dir(masks, sequence)}/<frame>.png (decisions in <frame>.json)")
    print(f"[{step + 1}] evaluate against the ground truth")
    result = evaluate_masks(masks, dataset, [sequence], min_pixels=DEMO_MIN_PIXELS)
    f = result.overall.figures()
    o = result.overall
    print(f"    pixels:    precision {f['precision']:.3f}, recall {f['recall']:.3f}, IoU {f['iou']:.3f}")
    print(
        f"    instances >= {DEMO_MIN_PIXELS} px: "
        f"moving recall {_fmt(f['instance_recall'])} ({o.moving_found}/{o.moving}), "
        f"parked rejection {_fmt(f['parked_rejection'])} ({o.parked_rejected}/{o.parked})"
    )
    print(
        f"    all sizes:        moving recall {_fmt(f['instance_recall_all'])} ({o.moving_found_all}/{o.moving_all}), "
        f"parked rejection {_fmt(f['parked_rejection_all'])} ({o.parked_rejected_all}/{o.parked_all})"
    )
    save_evaluation(masks, result.to_json())  # the report shows the figures
    print(f"    report:   {write_report(masks)} (the run at a glance: open it in a browser)")
    return masks


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.3f}"
