"""``datagen synth``: render a synthetic stereo street sequence with ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from base import CommandError, Progress

# The scenarios of datagen.synth.params.SCENARIOS (named here so that the parser imports no numpy).
SCENARIO_NAMES = ("default", "small-movers")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``synth`` subcommand to ``sub``."""
    p = sub.add_parser(
        "synth",
        help="render a synthetic stereo sequence (KITTI layout) with ground truth",
        description="Render a street-like stereo sequence in the KITTI Odometry layout, with GT depth, "
        "sparse depth, instance PNGs and moving-object masks (docs/synthetic.md).",
    )
    p.add_argument("--out", type=Path, required=True, help="output dataset folder")
    p.add_argument("--frames", type=int, default=30, help="number of frames (default 30)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.add_argument("--size", type=parse_size, default=(256, 512), metavar="HxW", help="image size (default 256x512)")
    p.add_argument("--sequence", default="00", help="sequence name (default 00)")
    p.add_argument(
        "--scenario",
        default="default",
        choices=sorted(SCENARIO_NAMES),
        help="default, or small-movers: plus far oncoming cars, crossing pedestrians and parked objects beside "
        "them over the whole sequence (docs/synthetic.md)",
    )
    p.set_defaults(func=run)


def parse_size(text: str) -> tuple[int, int]:
    """Parse ``--size``: ``"256x512"`` -> ``(256, 512)``, (H, W) in pixels.

    Raises:
        argparse.ArgumentTypeError: the text is not two integers joined by ``x``.
    """
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HxW such as 256x512, got {text!r}") from None
    return h, w


def run(args: argparse.Namespace) -> int:
    """Run ``datagen synth``: render the sequence and print what was written; returns 0."""
    result = render(args.out, args.frames, args.seed, args.size, args.sequence, args.scenario)
    print(
        f"rendered {result.frames} frames of {result.size[1]}x{result.size[0]} in {result.seconds:.1f} s "
        f"({result.moving_instances} moving, {result.parked_instances} parked objects) -> {result.out_dir}"
    )
    return 0


def render(out: Path, frames: int, seed: int, size: tuple[int, int], sequence: str, scenario: str = "default"):
    """Render with a progress bar; argument problems become a CommandError."""
    from datagen.synth import synthesize

    with Progress("render", frames) as bar:
        try:
            return synthesize(
                out, frames=frames, seed=seed, size=size, sequence=sequence, progress=bar.update, scenario=scenario
            )
        except ValueError as exc:
            raise CommandError(str(exc)) from None
