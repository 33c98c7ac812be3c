"""The whole ``datagen build-masks`` command as a user runs it, timed from outside (used by scaling.py).

:func:`time_command` starts the ``datagen`` console script in a child
process (so its dask workers start the way a user's do) on a fresh output
folder, with the code of a given checkout first on ``PYTHONPATH``, and
returns the wall seconds, the setup seconds the command printed (from
``run-report.json``) and the mean seconds per computed task of each stage.

:func:`depth_ceiling` measures what the machine allows per task: the real
classical depth stage of one frame, in one plain process alone and then in
two plain processes at once (no dask, no scheduler); the ratio of the
per-task medians is the per-task slowdown two workers cannot avoid.
"""

from __future__ import annotations

import concurrent.futures
import json
import multiprocessing
import os
import shutil
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "classical.yaml"
SEQUENCE = "00"
DEPTH_FRAME = 5  # a frame with both temporal neighbours
DEPTH_REPEATS = 3


@dataclass
class CommandRun:
    """One whole-command run."""

    code: str
    workers: int
    wall_s: float
    setup_s: float
    per_task_s: dict[str, float] = field(default_factory=dict)  # stage -> mean seconds per computed task
    task_s: float = 0.0  # summed over all computed tasks
    tasks: int = 0


def datagen_command(code_dir: Path) -> list[str]:
    """The console script a user runs (its imports resolve to ``code_dir`` through PYTHONPATH)."""
    script = Path(sys.executable).parent / "datagen"
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-c", "import sys; from datagen.cli import main; sys.exit(main(sys.argv[1:]))"]


def time_command(
    code: str,
    code_dir: Path,
    dataset: Path,
    out: Path,
    workers: int,
    size: tuple[int, int],
    frames: int,
    extra: Sequence[str] = (),
) -> CommandRun:
    """Run ``datagen build-masks`` once on a fresh ``out`` (``extra``: more options); raises if it fails."""
    shutil.rmtree(out, ignore_errors=True)
    # Each checkout with its own configs/classical.yaml: an older one may not know today's keys.
    config = Path(code_dir) / "configs" / "classical.yaml"
    argv = [*datagen_command(code_dir), "build-masks", "--config", str(config), "--dataset", str(dataset)]
    argv += ["--sequences", SEQUENCE, "--out", str(out), "--workers", str(workers), "--device", "cpu"]
    argv += ["--set", f"data.target_size=[{size[0]},{size[1]}]", "--frames", f"0:{frames - 1}", *extra]
    env = {**os.environ, "PYTHONPATH": str(code_dir)}
    start = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=str(code_dir))
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(
            f"{code}: build-masks --workers {workers} failed ({proc.returncode}):\n{proc.stderr[-3000:]}"
        )
    report = json.loads((out / "run-report.json").read_text())
    run = CommandRun(code, workers, wall, float(report["setup_s"]))
    for stage, s in report["stages"].items():
        if s["computed"]:
            run.per_task_s[stage] = s["task_s"] / s["computed"]
            run.task_s += s["task_s"]
            run.tasks += s["computed"]
    return run


def output_bytes(out: Path) -> dict[str, bytes]:
    """Masks, index_mask.json and aux files, by path relative to OUT."""
    root = out / "sequences"
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _depth_times(dataset: str, size: tuple[int, int], out: str, repeats: int) -> list[float]:
    """In a fresh process: seconds of the depth stage of one frame, ``repeats`` times after a warm-up."""
    from datagen.config import load_pipeline_config
    from datagen.masks.pipeline import compute_depth
    from datagen.run_resources import run_context

    cfg = load_pipeline_config(CONFIG, [f"data.target_size=[{size[0]},{size[1]}]", "runtime.device=cpu"])
    ctx = run_context(Path(dataset), (SEQUENCE,), cfg, Path(out), "cpu")
    compute_depth(ctx, SEQUENCE, DEPTH_FRAME, {})  # imports, reader, first-call allocations
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        compute_depth(ctx, SEQUENCE, DEPTH_FRAME, {})
        times.append(time.perf_counter() - start)
    return times


def depth_ceiling(dataset: Path, size: tuple[int, int], out: Path, repeats: int = DEPTH_REPEATS) -> tuple[float, float]:
    """(median s per depth task alone, per-task ratio with two plain processes at once)."""
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=ctx) as pool:
        # Both processes warm (imports, reader) before any timing; one runs alone, then both together.
        warm = [pool.submit(_depth_times, str(dataset), size, str(out), 0) for _ in range(2)]
        [f.result() for f in warm]
        alone = pool.submit(_depth_times, str(dataset), size, str(out), repeats).result()
        both = [pool.submit(_depth_times, str(dataset), size, str(out), repeats) for _ in range(2)]
        together = [t for f in both for t in f.result()]
    one = statistics.median(alone)
    return one, statistics.median(together) / one


def load_average() -> Optional[float]:
    """The 1-minute load average (None where unknown)."""
    try:
        return os.getloadavg()[0]
    except OSError:
        return None
