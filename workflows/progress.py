"""Progress of a run: a live bar per stage on a terminal, periodic lines in logs.

On a TTY every stage has a line that is redrawn in place (done/total, rate,
ETA, cached and failed counts). Elsewhere (CI logs, ``nohup``) it stays
quiet but for one line per stage that moved, every ``LOG_INTERVAL_S``
seconds, and the final counts. :func:`format_summary` is the table printed
at the end.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Mapping, Optional, TextIO

from base import BAR_WIDTH, LABEL_WIDTH, LOG_INTERVAL_S, eta_text, render_bar, stream_is_tty
from workflows.report import RunReport
from workflows.status import CACHED, COMPUTED, FAILED
from workflows.task_runner import Outcome

TTY_REFRESH_S = 0.5  # redraw period of the live bars
FAILURES_LISTED = 10  # failures named in the summary; the report has them all
REASONS_LISTED = 3  # reruns and repairs named in the summary; the report has them all


class _StageCount:
    def __init__(self, total: int):
        self.total = total
        self.done = 0
        self.computed = 0
        self.cached = 0
        self.failed = 0
        self.last_done: Optional[float] = None


class RunProgress:
    """Progress bars of a run's stages.

    Args:
        totals: tasks per stage, in display order.
        stream: where to write (stderr by default).
        enabled: False silences it.
        interval_s: seconds between log lines when ``stream`` is not a TTY.
    """

    def __init__(
        self,
        totals: Mapping[str, int],
        stream: Optional[TextIO] = None,
        enabled: bool = True,
        interval_s: float = LOG_INTERVAL_S,
    ):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and stream_is_tty(self.stream)
        self.interval_s = interval_s
        self.counts = {name: _StageCount(n) for name, n in totals.items() if n}
        self.start = time.monotonic()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._drawn = 0
        self._logged: dict[str, int] = {}

    def __enter__(self) -> "RunProgress":
        if self.enabled and self.counts:
            self._thread = threading.Thread(target=self._tick, name="run-progress", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, outcome: Outcome) -> None:
        """Count one finished task."""
        with self._lock:
            c = self.counts.get(outcome.id.stage)
            if c is None:
                return
            c.done += 1
            c.last_done = time.monotonic()
            if outcome.status == COMPUTED:
                c.computed += 1
            elif outcome.status == CACHED:
                c.cached += 1
            elif outcome.status == FAILED:
                c.failed += 1

    def close(self) -> None:
        """Stop redrawing and write the final state."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
            self._render(final=True)

    def line(self, name: str, now: Optional[float] = None) -> str:
        """``moving       [######------] 12/30  3.10/s  ETA 6s  4 cached``"""
        now = time.monotonic() if now is None else now
        c = self.counts[name]
        # Rate of computed tasks only: cached ones arrive at once and say nothing of speed.
        elapsed = (c.last_done if c.done >= c.total and c.last_done else now) - self.start
        rate = c.computed / elapsed if elapsed > 0 else 0.0
        eta = f"done in {elapsed:.1f}s" if c.done >= c.total else eta_text(c.total - c.done, rate)
        extra = "".join(f"  {n} {what}" for n, what in ((c.cached, "cached"), (c.failed, "failed")) if n)
        return (
            f"{name:<{LABEL_WIDTH}} {render_bar(c.done, c.total, BAR_WIDTH)} {c.done}/{c.total}  "
            f"{rate:.2f}/s  {eta}{extra}"
        )

    def _tick(self) -> None:
        period = TTY_REFRESH_S if self.tty else self.interval_s
        while not self._stop.wait(period):
            self._render(final=False)

    def _render(self, final: bool) -> None:
        with self._lock:
            now = time.monotonic()
            if self.tty:
                out = f"\033[{self._drawn}F" if self._drawn else ""
                out += "".join(self.line(name, now) + "\033[K\n" for name in self.counts)
                self._drawn = len(self.counts)
                self.stream.write(out)
            else:
                for name, c in self.counts.items():
                    # A stage that has not moved since its last line stays quiet,
                    # at the end too: a finished stage's line is printed once.
                    moved = self._logged.get(name) != c.done if final else self._logged.get(name, 0) != c.done
                    if moved:
                        self._logged[name] = c.done
                        self.stream.write(self.line(name, now) + "\n")
            self.stream.flush()


def format_summary(report: RunReport, report_path: Optional[str] = None) -> str:
    """The final table: tasks, computed/cached/failed/skipped and seconds per stage."""
    head = (
        f"{'stage':<{LABEL_WIDTH}} {'tasks':>6} {'computed':>9} {'cached':>7} {'failed':>7} {'skipped':>8} "
        f"{'task s':>8} {'wall s':>8}"
    )
    lines = [head, "-" * len(head)]
    for name, s in report.stages.items():
        lines.append(
            f"{name:<{LABEL_WIDTH}} {s.tasks:>6} {s.computed:>9} {s.cached:>7} {s.failed:>7} {s.skipped:>8} "
            f"{s.task_s:>8.2f} {s.wall_s:>8.2f}"
        )
    computed = sum(s.computed for s in report.stages.values())
    lines.append(
        f"{report.frames} frames, {computed} tasks computed in {report.wall_s:.1f}s "
        f"({report.setup_s:.1f}s setup, {report.frames_per_s:.2f} frames/s after it) on {report.cluster}"
    )
    failures = report.with_status(FAILED)
    if failures:
        where = f" (tracebacks in {report_path})" if report_path else ""
        lines.append(f"{len(failures)} task(s) failed{where}:")
        for o in failures[:FAILURES_LISTED]:
            err = f"{o.error.type}: {o.error.message}" if o.error else (o.reason or "")
            lines.append(f"  {o.id.label}: {err} ({o.attempts} attempt(s))")
        if len(failures) > FAILURES_LISTED:
            lines.append(f"  ... and {len(failures) - FAILURES_LISTED} more")
    partial = sum(o.partial for o in report.outcomes)
    if partial:
        lines.append(
            f"{partial} task(s) ran without a failed input (partial results, not cached: the next run redoes them)"
        )
    if report.rerun:
        lines.append(f"{len(report.rerun)} cached task(s) ran again: " + _reasons(report.rerun))
    if report.repaired:
        lines.append(
            f"{len(report.repaired)} corrupt cache entr{'y' if len(report.repaired) == 1 else 'ies'} "
            "deleted and recomputed: " + _reasons(report.repaired)
        )
    cancelled = len(report.with_status("cancelled"))
    if cancelled:
        lines.append(f"{cancelled} task(s) not run (the run stopped early)")
    return "\n".join(lines)


def _reasons(items: list[dict]) -> str:
    """``depth of sequence 00, frame 3 (why); ...`` for the first few items."""
    text = "; ".join(
        f"{i['stage']} of sequence {i['sequence']}, "
        + ("all frames" if i["frame"] is None else f"frame {i['frame']}")
        + f" ({i['reason']})"
        for i in items[:REASONS_LISTED]
    )
    return text + (f"; ... and {len(items) - REASONS_LISTED} more" if len(items) > REASONS_LISTED else "")
