"""Accuracy of a moving-object rule, per synthetic seed: the tables of docs/mask-rule.md.

For each seed, a ``--frames`` sequence at ``--size`` from ``datagen synth``
(made once under ``--data``), ``datagen build-masks`` with ``--config`` and
the ``--set`` overrides (in this process, previews off), then ``datagen
evaluate`` (docs/evaluation.md) at every ``--min-pixels`` size limit. Prints,
per seed suite (the tuning seeds, the test seeds never used for a decision,
or ``--seeds``), one row per seed: pixel IoU, precision, recall, then moving
recall and parked rejection over the instance-frames of at least each size
limit, and whether the seed passes the bar of issue 13 (on the first size
limit: IoU >= 0.9, moving recall >= 0.85, parked rejection >= 0.95); then
the seeds passing, the worst margin and the pooled figures.

``--today`` runs the same config a second time with the options of issue 13
off (:data:`TODAY`, today's behaviour) and prints that table too, with
whether each seed's figures at the largest size limit are not below it (the
issue's second condition). ``--before KEY=VALUE`` gives that baseline by
hand instead, ``--before-config FILE`` another config file (issue 26: the
classical.yaml of main before it, ``git show main:configs/classical.yaml``).

Issue 26: ``--scenario small-movers`` renders ``datagen synth --scenario
small-movers`` sequences (far oncoming cars, crossing pedestrians, parked
objects beside them) and takes that scenario's suites (``movers-tuning``,
``movers-test``); ``--frames 16,24`` runs every length. Each row also gives
the undecided instance-frames (of at least the first size limit: how many,
of how many, and how many the ground truth calls moving; docs/evaluation.md).

Stage results are cached per seed under ``--work`` (the stage cache keys them
by the config that affects them), so a sweep over moving or match keys
recomputes only those stages: the depth of a seed is computed once.

``--explain`` lists, per seed, the instance-frames the rule gets wrong
(moving ones not found, parked ones covered) with what the ground truth says
of them (motion, hard case, size) and the match stage's record (moving
ratio, evidence pixels, matches): where to look first.

    python benchmarks/mask_rule.py [--config configs/classical.yaml] [--today] [--before-config FILE]
        [--suite tuning|test|both] [--seeds 0-7,10] [--set moving.temporal_reduction=mean ...]
        [--frames 24 | 16,24] [--scenario default|small-movers] [--size 256x512] [--min-pixels 20,256]
        [--data DIR] [--work DIR] [--json FILE] [--explain]

NOTE: the seeds a rule was tuned on say little about other scenes; keep
some seeds out of every decision and report them separately (docs/mask-rule.md).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

import common
import numpy as np

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "classical.yaml"
FRAMES = 24  # issue 13's acceptance: 24 frames (every hard case is staged within the first 10)
SIZE = (256, 512)
SEQUENCE = "00"
MIN_PIXELS = (20, 256)  # the bar's size limit (issue 13), and 16 x 16 at 256 x 512 (issue 4)
BAR = {"iou": 0.9, "instance_recall": 0.85, "parked_rejection": 0.95}  # issue 13, acceptance 1
SUITES = {
    "tuning": (0, 1, 2, 3, 4, 5, 6, 7, 10, 13, 14),  # every decision of docs/mask-rule.md was taken on these
    "test": (30, 31, 32),  # never used for a decision
    # Issue 26 (--scenario small-movers, 16 and 24 frames): its options were chosen on these ...
    "movers-tuning": (50, 51, 52, 53, 54, 55, 56, 57),
    # ... and these were run once, after the choice. Fixed before any rule change of issue 26's second part (the
    # first part's helper may have looked at 40-45, so they are neither tuning nor test seeds now).
    "movers-test": (60, 61, 62, 63, 64, 65),
}
SCENARIO_SUITES = {"default": ("tuning", "test"), "small-movers": ("movers-tuning", "movers-test")}
# configs/classical.yaml with issue 13's options off: its behaviour before them (``--today``). The shipped
# moving.pool_min_instance_pixels 100 with min_evidence_pixels 1 is today's min_evidence_pixels 100 under
# instance pooling (the same tables on every tuning seed, docs/mask-rule.md).
TODAY = ("moving.far_frames=0", "match.track_frames=1")
PIXEL_COLUMNS = ("iou", "precision", "recall")
INSTANCE_COLUMNS = ("instance_recall", "parked_rejection")
UNDECIDED_COLUMNS = ("instances", "undecided", "undecided_moving")  # counts (datagen evaluate), first size limit


def dataset(data: Path, seed: int, frames: int, size: tuple[int, int], scenario: str = "default") -> Path:
    """The seed's synthetic sequence, rendered on first use."""
    from datagen.synth import synthesize

    root = data / _case(frames, size, scenario) / f"seed{seed}"
    if not (root / "gt" / SEQUENCE / "instances.json").exists():
        synthesize(root, frames=frames, seed=seed, size=size, scenario=scenario)
    return root


def _case(frames: int, size: tuple[int, int], scenario: str) -> str:
    """The folder name of one length, size and scenario (the default scenario's as before)."""
    name = f"f{frames}-{size[0]}x{size[1]}"
    return name if scenario == "default" else f"{name}-{scenario}"


def build(root: Path, out: Path, work: Path, config: Path, overrides: list[str], size: tuple[int, int]) -> None:
    """build-masks on sequence 00 in this process, quietly; raises on a non-zero exit."""
    from datagen.cli import main

    sets = [f"workflow.work_dir={work}", "export.previews=false", f"data.target_size=[{size[0]},{size[1]}]", *overrides]
    args = [
        "build-masks",
        "--config",
        str(config),
        "--dataset",
        str(root),
        "--sequences",
        SEQUENCE,
        "--out",
        str(out),
        "--workers",
        "0",
        "--device",
        "cpu",
        # The export stage's cache does not know the output folder: run it again.
        "--force",
        "export",
    ]
    for s in sets:
        args += ["--set", s]
    log = io.StringIO()
    with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        code = main(args)
    if code != 0:
        raise RuntimeError(f"build-masks failed on {root} (exit {code}):\n{log.getvalue()}")


def explain(root: Path, out: Path, min_pixels: int) -> list[str]:
    """One line per wrong instance-frame of at least ``min_pixels`` pixels."""
    from datagen.masks.evaluation import FOUND_COVERAGE, REJECTED_UNCOVERED, read_labels

    table = json.loads((root / "gt" / SEQUENCE / "instances.json").read_text())
    info = {inst["value"]: inst for inst in table["instances"]}
    lines = []
    for path in sorted((out / "sequences" / SEQUENCE / "mvobj_mask").glob("*.npy")):
        frame = int(path.stem)
        pred = np.load(path)
        labels = read_labels(root, SEQUENCE, frame, pred.shape)
        aux = json.loads((out / "sequences" / SEQUENCE / "aux" / f"{frame:06d}.json").read_text())
        records = {r["id"]: r for r in aux["instances"]}
        for value in np.unique(labels[labels > 0]).tolist():
            gt = info.get(value)
            mask = labels == value
            n = int(mask.sum())
            if gt is None or n < min_pixels:
                continue
            covered = float(pred[mask].mean())
            wrong = covered < FOUND_COVERAGE if gt["state"] == "moving" else covered > 1 - REJECTED_UNCOVERED
            if not wrong:
                continue
            r = records.get(value, {})
            ratio = r.get("moving_ratio")
            nb = [m and m.get("moving_ratio") for m in (r.get("match_prev"), r.get("match_next"))]
            lines.append(
                f"  frame {frame:2d} {gt['state']:6s} {value} {gt['motion']:14s} {n:6d} px"
                f" speed {gt['speed']:.2f} plain {int(gt['plain'])} cases {','.join(gt['hard_cases']) or '-':24s}"
                f" decision {r.get('decision', '?'):9s} ratio {_num(ratio)} evidence {r.get('evidence_pixels', 0)}"
                f" matches {_num(nb[0])}/{_num(nb[1])} track {_num(r.get('mean_ratio'))}"
            )
    return lines


def _num(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def passes(row: dict, limit: int) -> bool:
    """The bar of issue 13 on the figures at ``limit`` pixels."""
    f = {"iou": row["iou"], **{k: row[f"{k}@{limit}"] for k in INSTANCE_COLUMNS}}
    return all(f[k] is not None and f[k] >= bar for k, bar in BAR.items())


def margin(row: dict, limit: int) -> float:
    """The smallest margin to the bar of issue 13 at ``limit`` pixels (negative: below it)."""
    f = {"iou": row["iou"], **{k: row[f"{k}@{limit}"] for k in INSTANCE_COLUMNS}}
    return min((f[k] if f[k] is not None else 0.0) - bar for k, bar in BAR.items())


def not_below(row: dict, before: dict, limit: int) -> bool:
    """The instance figures at ``limit`` pixels are not below ``before``'s."""
    return all(
        before[f"{k}@{limit}"] is None or (row[f"{k}@{limit}"] or 0.0) >= before[f"{k}@{limit}"] - 1e-9
        for k in INSTANCE_COLUMNS
    )


def run_suite(args, seeds, frames: int, config: Path, overrides: list[str], label: str) -> dict:
    """Build and evaluate every seed; print the table; return the rows and pooled figures."""
    from datagen.masks.evaluation import Counts, evaluate_masks

    limits = args.min_pixels
    columns = [*PIXEL_COLUMNS, *(f"{k}@{m}" for m in limits for k in INSTANCE_COLUMNS)]
    print(f"\n{label}: config {config} {' '.join(overrides)}")
    print(
        f"{frames} frames at {args.size[0]}x{args.size[1]}, scenario {args.scenario}; pass = the bar at >= "
        f"{limits[0]} px; undecided: instance-frames >= {limits[0]} px left undecided (of all, GT moving)"
    )
    common.print_markdown_head(["seed", *columns, "undecided", "pass"])
    pooled = {m: Counts() for m in limits}
    rows, notes = {}, []
    for seed in seeds:
        root = dataset(args.data, seed, frames, args.size, args.scenario)
        work = args.work / _case(frames, args.size, args.scenario) / f"seed{seed}"
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "masks"
            build(root, out, work, config, overrides, args.size)
            row = {}
            for m in limits:
                result = evaluate_masks(out, root, [SEQUENCE], min_pixels=m)
                pooled[m].add(result.overall)
                f = result.overall.figures()
                row.update({k: f[k] for k in PIXEL_COLUMNS})
                row.update({f"{k}@{m}": f[k] for k in INSTANCE_COLUMNS})
                row.update({f"{k}@{m}": getattr(result.overall, k) for k in UNDECIDED_COLUMNS})
            if args.explain:
                notes += [f"seed {seed}:", *explain(root, out, limits[0])]
        rows[seed] = row
        ok = "yes" if passes(row, limits[0]) else "no"
        cells = " | ".join(_num(row[c]) for c in columns)
        print(f"| {seed} | {cells} | {_undecided(row, limits[0])} | {ok} |", flush=True)
    worst = min(margin(r, limits[0]) for r in rows.values())
    print(f"passing {sum(passes(r, limits[0]) for r in rows.values())} of {len(rows)}; worst margin {worst:+.3f}")
    total = {}
    for m in limits:
        f = pooled[m].figures()
        total.update({k: f[k] for k in PIXEL_COLUMNS})
        total.update({f"{k}@{m}": f[k] for k in INSTANCE_COLUMNS})
        total.update({f"{k}@{m}": getattr(pooled[m], k) for k in UNDECIDED_COLUMNS})
    print(
        "pooled: " + ", ".join(f"{c} {_num(total[c])}" for c in columns) + f", undecided {_undecided(total, limits[0])}"
    )
    if notes:
        print("\n".join(notes))
    return {"frames": frames, "config": str(config), "overrides": overrides, "seeds": rows, "pooled": total}


def _undecided(row: dict, limit: int) -> str:
    """``undecided/instances (GT moving)`` of a row at ``limit`` pixels."""
    return f"{row[f'undecided@{limit}']}/{row[f'instances@{limit}']} ({row[f'undecided_moving@{limit}']} moving)"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=CONFIG)
    p.add_argument("--suite", choices=("tuning", "test", "both"), default="both", help="of the scenario's suites")
    p.add_argument("--seeds", type=common.parse_seeds, default=None, help="instead of --suite, e.g. 0-7,10,13,14")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--today", action="store_true", help="also run with issue 13's keys at their defaults")
    p.add_argument("--before", action="append", default=[], metavar="KEY=VALUE", help="the baseline's overrides")
    p.add_argument(
        "--before-config", type=Path, default=None, help="the baseline's config file (e.g. main's classical.yaml)"
    )
    p.add_argument("--frames", type=common.parse_seeds, default=[FRAMES], help="sequence lengths, e.g. 16,24")
    p.add_argument("--scenario", default="default", help="datagen synth's scenario (default, small-movers)")
    p.add_argument("--size", type=common.parse_size, default=SIZE)
    p.add_argument("--data", type=Path, default=Path(tempfile.gettempdir()) / "mask-rule-data")
    p.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "mask-rule-work")
    p.add_argument("--min-pixels", type=common.parse_seeds, default=list(MIN_PIXELS), help="size limits, e.g. 20,256")
    p.add_argument("--json", type=Path, default=None, help="write the figures per seed")
    p.add_argument("--explain", action="store_true", help="list the wrong instance-frames (first size limit)")
    args = p.parse_args()

    tuning, test = SCENARIO_SUITES.get(args.scenario, SCENARIO_SUITES["default"])
    if args.seeds:
        suites = {"seeds": args.seeds}
    else:
        names = {"tuning": (tuning,), "test": (test,), "both": (tuning, test)}[args.suite]
        suites = {name: SUITES[name] for name in names}
    before = args.before or (list(TODAY) if args.today else [])
    baseline = before or args.before_config is not None
    report: dict = {"config": str(args.config), "scenario": args.scenario, "size": list(args.size), "suites": {}}
    for frames in args.frames:
        for name, seeds in suites.items():
            label = f"{name} seeds, {frames} frames"
            entry = {"after": run_suite(args, seeds, frames, args.config, args.overrides, label)}
            if baseline:
                config = args.before_config or args.config
                entry["before"] = run_suite(args, seeds, frames, config, [*args.overrides, *before], f"{label}, before")
                limit = args.min_pixels[-1]
                before_rows = entry["before"]["seeds"]
                worse = [s for s, row in entry["after"]["seeds"].items() if not not_below(row, before_rows[s], limit)]
                print(f"{label}: figures at >= {limit} px below the baseline's on seeds {worse or 'none'}")
            report["suites"][f"{name}@{frames}"] = entry
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
