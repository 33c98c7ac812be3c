"""Helpers shared by the benchmark scripts: timing, tables, threads, inputs, and older code to compare against.

The scripts run as ``python benchmarks/<script>.py`` from the repository root. Python
then puts ``benchmarks/`` first on ``sys.path``, so ``import common`` (and
``import official_baseline``, ``import command_timing``) needs no path edit.
Nothing here imports the project's packages at module level: a child process
running an older checkout's code (:class:`BaselineProcess`) imports this
module too.

Older code: a benchmark comparing against an older implementation times the
older *commit*, never a copy of its code under benchmarks/:
``--baseline-commit REV`` checks it out once in a detached git worktree under
out/bench/worktrees/ (reused by later runs), ``--baseline-code DIR`` takes a
checkout you made. The older code runs in a child process whose
``PYTHONPATH`` is that checkout, with that checkout's own configs.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import math
import os
import subprocess
import sys
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Optional

REPO = Path(__file__).resolve().parents[1]
WORKTREES = REPO / "out" / "bench" / "worktrees"
# The classical depth stage before its OpenCV plane sweep (the parent of 34f66c5): the "old" of
# build_masks.py and depth_accuracy.py.
CLASSICAL_DEPTH_BASELINE = "bb10e020113787caa761eccde62e8881958c500d"
# Cost-volume inputs of cost_volume.py, model_forward.py and build_masks.py: 2 frames, 32 steps, 2 threads.
HEIGHT, WIDTH, THREADS = 256, 512, 2
SERVE_FLAG = "--serve-baseline"
_REPLY = "\x1ebenchmark-reply "  # marks the child's replies among whatever else its code prints


# ---------------------------------------------------------------- timing and tables


def alternating_times(
    cases: Mapping[str, Callable[[], Any]], repeats: int, sync: Callable[[], None] = lambda: None
) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """(wall, CPU) seconds of each case, ``repeats`` each after one untimed warm-up call each.

    The cases alternate within every repeat, so machine load hits them alike;
    ``sync`` ends every call (``torch.cuda.synchronize`` on a GPU).
    """
    wall: dict[str, list[float]] = {name: [] for name in cases}
    cpu: dict[str, list[float]] = {name: [] for name in cases}
    for fn in cases.values():  # warm-up (allocators, oneDNN primitives), not timed
        fn()
    sync()
    for _ in range(repeats):
        for name, fn in cases.items():
            start_wall, start_cpu = time.perf_counter(), time.process_time()
            fn()
            sync()
            wall[name].append(time.perf_counter() - start_wall)
            cpu[name].append(time.process_time() - start_cpu)
    return wall, cpu


def print_head(head: str) -> None:
    """A table's header line and a rule as long."""
    print(head)
    print("-" * len(head))


def print_markdown_head(columns: list[str]) -> None:
    """A Markdown table's header and separator rows."""
    print("| " + " | ".join(columns) + " |")
    print("|---" * len(columns) + "|")


def load_line() -> str:
    """The load averages, as the tables' last line: the timings mean little on a loaded machine."""
    return "load average: " + " ".join(f"{x:.1f}" for x in os.getloadavg()) + " (other processes share these cores)"


@contextlib.contextmanager
def torch_threads(count: int) -> Iterator[None]:
    """torch's intra-op threads set to ``count`` inside, restored after."""
    import torch

    saved = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(saved)


def parse_seeds(text: str) -> list[int]:
    """``"0-3,10"`` -> [0, 1, 2, 3, 10]."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        seeds += list(range(int(lo), int(hi or lo) + 1))
    return seeds


def parse_size(text: str) -> tuple[int, int]:
    """``"256x512"`` -> (256, 512): height, width."""
    h, _, w = text.lower().partition("x")
    return int(h), int(w)


# ---------------------------------------------------------------- cost-volume inputs


def make_inputs(batch: int, height: int = HEIGHT, width: int = WIDTH, seed: int = 0, device: str = "cpu"):
    """Keyframe, pose, intrinsics, 2 frames, their poses and intrinsics (lists), depths; on ``device``.

    Images (B, 3, H, W) of seeded smooth texture plus noise, KITTI-like
    intrinsics (B, 4, 4), forward motion of 0.8 m either way; the 32 depths
    of ``monorec.cost_volume``. The random images are drawn on the CPU, so
    every device gets the same inputs.
    """
    import torch

    from monorec.cost_volume import cost_volume_depths

    g = torch.Generator().manual_seed(seed)

    def image():
        coarse = torch.rand(batch, 3, height // 8, width // 8, generator=g)
        smooth = torch.nn.functional.interpolate(coarse, size=(height, width), mode="bilinear", align_corners=False)
        return 0.8 * smooth + 0.2 * torch.rand(batch, 3, height, width, generator=g) - 0.5

    k = torch.eye(4)
    k[0, 0] = k[1, 1] = 489.2307 * height / 256
    k[0, 2], k[1, 2] = 248.3112 * width / 512, 126.6926 * height / 256
    k = k.expand(batch, 4, 4).contiguous()
    poses = []
    for sign in (-1, 1):
        p = torch.eye(4)
        p[0, 3], p[2, 3] = 0.05 * sign, 0.8 * sign
        a = 0.01 * sign
        p[0, 0] = p[2, 2] = math.cos(a)
        p[0, 2], p[2, 0] = math.sin(a), -math.sin(a)
        poses.append(p.expand(batch, 4, 4).contiguous())
    keyframe_pose = torch.eye(4).expand(batch, 4, 4).contiguous()
    inputs = (image(), keyframe_pose, k, [image(), image()], poses, [k, k], cost_volume_depths())
    to = lambda x: [t.to(device) for t in x] if isinstance(x, list) else x.to(device)
    return tuple(to(x) for x in inputs)


# ---------------------------------------------------------------- older code


def add_baseline_options(parser: argparse.ArgumentParser, default_commit: Optional[str] = None) -> None:
    """``--baseline-commit REV`` and ``--baseline-code DIR`` (which wins): the older code to time beside this."""
    parser.add_argument(
        "--baseline-commit",
        default=default_commit,
        metavar="REV",
        help=f"older commit to compare against, checked out in a git worktree under {WORKTREES.relative_to(REPO)}/"
        + (f" (default {default_commit[:7]})" if default_commit else ""),
    )
    parser.add_argument(
        "--baseline-code", type=Path, default=None, metavar="DIR", help="a checkout of older code (instead of a REV)"
    )


def baseline_code(args: argparse.Namespace) -> Optional[Path]:
    """The checkout the options of :func:`add_baseline_options` name (made if needed), or None."""
    if args.baseline_code is not None:
        return args.baseline_code.resolve()
    return worktree(args.baseline_commit) if args.baseline_commit else None


def _git(*args: str) -> str:
    done = subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"git {' '.join(args)} failed: {done.stderr.strip()}")
    return done.stdout.strip()


def worktree(rev: str, root: Path = WORKTREES) -> Path:
    """A detached git worktree of commit ``rev`` under ``root``: made on first use, reused after.

    Raises:
        RuntimeError: ``rev`` is not a commit of this repository (a shallow
            clone may lack it: fetch it, or pass ``--baseline-code DIR``), or
            the folder is there but holds something else.
    """
    try:
        sha = _git("rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}")
    except RuntimeError:
        raise RuntimeError(f"{rev} is not a commit here (fetch it, or pass --baseline-code DIR)") from None
    path = root / sha[:12]
    if path.exists():
        head = subprocess.run(["git", "-C", str(path), "rev-parse", "HEAD"], capture_output=True, text=True)
        if (path / ".git").is_file() and head.stdout.strip() == sha:  # a worktree has a .git file
            return path
        raise RuntimeError(f"{path} is not a checkout of {sha}: remove it (git worktree remove --force {path})")
    root.mkdir(parents=True, exist_ok=True)
    _git("worktree", "prune")  # a worktree folder deleted by hand leaves its registration behind
    print(f"checking out {sha[:12]} into {path} (once) ...", file=sys.stderr, flush=True)
    _git("worktree", "add", "--detach", str(path), sha)
    return path


def _package_folder(name: str) -> Optional[Path]:
    """The folder holding the package ``import name`` would load (without importing it)."""
    spec = importlib.util.find_spec(name)
    return Path(spec.origin).resolve().parents[1] if spec and spec.origin else None


class BaselineProcess:
    """A child process that runs functions of a benchmark script with another checkout's code.

    The child is ``python SCRIPT --serve-baseline`` in the checkout's folder
    with ``PYTHONPATH`` set to it, so its ``import datagen`` is the checkout's
    (checked on start); the script hands :func:`serve` the functions it
    offers. Calls go one at a time, as JSON lines: arguments and results are
    JSON values (paths as strings). Use it as a context manager.
    """

    def __init__(self, script: Path, code: Path):
        env = {**os.environ, "PYTHONPATH": str(code)}
        self.code = code
        command = [sys.executable, str(script), SERVE_FLAG]
        pipe = subprocess.PIPE
        self._proc = subprocess.Popen(command, stdin=pipe, stdout=pipe, text=True, env=env, cwd=str(code))
        found = self.call("code_folder")
        if found is None or Path(found) != code.resolve():
            self.close()
            raise RuntimeError(f"the baseline process imports datagen from {found}, not from {code}")

    def call(self, function: str, *args: Any) -> Any:
        """``function(*args)`` in the child; raises RuntimeError with the child's traceback if it raised."""
        self._proc.stdin.write(json.dumps([function, list(args)]) + "\n")
        self._proc.stdin.flush()
        for line in self._proc.stdout:
            before, mark, reply = line.partition(_REPLY)
            if not mark:
                sys.stderr.write(line)  # printed by the code below Python's sys.stdout
                continue
            sys.stderr.write(before)
            answer = json.loads(reply)
            if "error" in answer:
                raise RuntimeError(f"{function} with the code of {self.code} failed:\n{answer['error']}")
            return answer["result"]
        raise RuntimeError(f"the baseline process ended (exit {self._proc.wait()}) during {function}")

    def close(self) -> None:
        """End the child (it leaves when its input closes)."""
        if self._proc.stdin and not self._proc.stdin.closed:
            self._proc.stdin.close()
        self._proc.wait(timeout=60)

    def __enter__(self) -> BaselineProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def serve(functions: Mapping[str, Callable[..., Any]]) -> int:
    """The child's side of :class:`BaselineProcess`: answer calls read from stdin until it closes."""
    offered = {"code_folder": lambda: str(_package_folder("datagen")), **functions}
    replies = sys.stdout
    for line in sys.stdin:
        name, args = json.loads(line)
        try:
            with contextlib.redirect_stdout(sys.stderr):  # only replies on stdout
                answer = {"result": offered[name](*args)}
        except Exception:
            answer = {"error": traceback.format_exc()}
        replies.write(_REPLY + json.dumps(answer) + "\n")
        replies.flush()
    return 0


def warn_if_other_code() -> None:
    """A note on stderr when ``import datagen`` would load another checkout than this one (install, PYTHONPATH)."""
    found = _package_folder("datagen")
    if found != REPO:
        print(f"note: timing the datagen of {found}, not of {REPO} (check PYTHONPATH)", file=sys.stderr)
