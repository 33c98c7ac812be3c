"""Terminal progress: a live bar on a TTY, a line every few seconds in logs.

The pieces every progress display of the project shares: the bar, the ETA
text, whether a stream is a terminal, and :class:`Progress`, the bar of one
task with a known total. ``datagen``'s commands use :class:`Progress` as it
is; training (:mod:`monorec.training.progress`) and the multi-stage bars of
a workflow run (:mod:`workflows.progress`) build on it, which is why it
lives in ``monorec``: every other package may import it.
"""

from __future__ import annotations

import sys
import time
from typing import Optional, TextIO

LOG_INTERVAL_S = 5.0  # how often a non-TTY stream gets a progress line
BAR_WIDTH = 24
LABEL_WIDTH = 12


def stream_is_tty(stream: TextIO) -> bool:
    """Whether ``stream`` is a terminal (bars are redrawn in place there).

    Args:
        stream: any text stream; one without ``isatty`` counts as a log.

    Returns:
        True for a terminal.
    """
    return hasattr(stream, "isatty") and stream.isatty()


def render_bar(done: int, total: int, width: int = BAR_WIDTH) -> str:
    """The bar itself: ``[#####-----]``, ``width`` characters between the brackets.

    Args:
        done: finished items.
        total: all items; 0 draws a full bar (nothing to do is done).
        width: characters between the brackets.

    Returns:
        The bar, brackets included.
    """
    # Clamped: a count past its total must not draw a bar wider than its column.
    frac = min(max(done / total, 0.0), 1.0) if total else 1.0
    filled = int(round(frac * width))
    return "[" + "#" * filled + "-" * (width - filled) + "]"


def eta_text(remaining: float, rate: float) -> str:
    """``ETA 6s`` for ``remaining`` items at ``rate`` items per second.

    Args:
        remaining: items still to do.
        rate: items per second so far; 0 before the first one.

    Returns:
        ``ETA <seconds>s``, or ``ETA ?`` while there is no rate to go by.
    """
    return f"ETA {remaining / rate:.0f}s" if rate > 0 else "ETA ?"


class Progress:
    """Progress of one named task with a known total.

    On a TTY :meth:`update` redraws one line in place; elsewhere it writes a
    line at most every ``interval_s`` seconds, and one when the count
    reaches the total. Subclasses change what stands between the count and
    the ETA (:meth:`stats`) and the column widths (``label_width``,
    ``bar_width``).

    Args:
        label: what is counted (e.g. ``"render"``).
        total: number of items.
        done: items already done before this session (a resumed task); the
            rate and the ETA go by the items done since.
        stream: where to write; stderr by default.
        enabled: False silences it entirely.
        interval_s: seconds between lines when ``stream`` is not a TTY.
    """

    label_width = LABEL_WIDTH
    bar_width = BAR_WIDTH

    def __init__(
        self,
        label: str,
        total: int,
        done: int = 0,
        stream: Optional[TextIO] = None,
        enabled: bool = True,
        interval_s: float = LOG_INTERVAL_S,
    ):
        self.label = label
        self.total = max(int(total), 0)
        self.done = done
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.interval_s = interval_s
        self.tty = enabled and stream_is_tty(self.stream)
        self.start = time.monotonic()
        self._last_log = self.start
        self._done_before = done

    @property
    def session_done(self) -> int:
        """Items done since this display started."""
        return self.done - self._done_before

    def update(self, done: int, total: Optional[int] = None) -> None:
        """Set the count of finished items (and optionally a new total)."""
        self.done = done
        if total is not None:
            self.total = total
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self.line(now) + "\033[K")
            self.stream.flush()
        elif now - self._last_log >= self.interval_s or self.done >= self.total:
            self._last_log = now
            self.stream.write(self.line(now) + "\n")
            self.stream.flush()

    def advance(self, n: int = 1) -> None:
        """Count ``n`` more finished items."""
        self.update(self.done + n)

    def close(self) -> None:
        """End the TTY line (a log has nothing to end)."""
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()

    def elapsed(self, now: Optional[float] = None) -> float:
        """Seconds since this display started (never 0: it divides)."""
        now = time.monotonic() if now is None else now
        return max(now - self.start, 1e-9)

    def stats(self, elapsed: float) -> str:
        """What stands between the count and the ETA: the rate, ``3.10/s``."""
        return f"{self.session_done / elapsed:.2f}/s"

    def eta(self, elapsed: float) -> str:
        """``ETA 6s`` while running, the seconds it took once done."""
        if self.done >= self.total:
            return f"{elapsed:.1f}s"
        return eta_text(self.total - self.done, self.session_done / elapsed)

    def line(self, now: Optional[float] = None) -> str:
        """``label        [#####-----] 12/30  3.10/s  ETA 6s``"""
        elapsed = self.elapsed(now)
        bar = render_bar(self.done, self.total, self.bar_width)
        return (
            f"{self.label:<{self.label_width}} {bar} {self.done}/{self.total}  "
            f"{self.stats(elapsed)}  {self.eta(elapsed)}"
        )

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
