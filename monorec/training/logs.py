"""Run logs in the output folder: ``metrics.csv`` (one row per epoch), ``steps.csv``
(one row per optimisation step) and, when the package is installed, TensorBoard.

The CSV files are rewritten whole when a row brings a new column and are cut
back to the checkpoint's step on resume, so a resumed run continues them
without duplicates.
"""

from __future__ import annotations

import contextlib
import csv
import math
import sys
from pathlib import Path
from typing import Iterable, Mapping, Optional

from base import atomic_path, named_os_errors

EPOCHS_CSV = "metrics.csv"
STEPS_CSV = "steps.csv"
TENSORBOARD_DIR = "tensorboard"
FLOAT_DIGITS = 8  # significant digits of floats in the CSV files


def _fmt(value) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.{FLOAT_DIGITS}g}"
    return str(value)


class CsvLog:
    """Rows of named values appended to a CSV file.

    Args:
        path: the file.
        key: the column that orders rows (``epoch`` or ``step``).
    """

    def __init__(self, path: Path, key: str):
        self.path, self.key = Path(path), key
        self.columns: list[str] = []
        self.rows: list[dict[str, str]] = []
        if self.path.is_file():
            with open(self.path, newline="") as handle:
                reader = csv.DictReader(handle)
                self.columns = list(reader.fieldnames or [])
                self.rows = list(reader)

    def truncate(self, last: int) -> None:
        """Drop rows whose key is beyond ``last`` (work after the checkpoint being resumed)."""
        kept = [r for r in self.rows if int(r[self.key]) <= last]
        if len(kept) != len(self.rows):
            self.rows = kept
            self._rewrite()

    def append(self, row: Mapping[str, object]) -> None:
        """Append one row; a new column (or a missing file) rewrites the whole file, else the row is appended."""
        text = {k: _fmt(v) for k, v in row.items()}
        new = [k for k in text if k not in self.columns]
        self.rows.append(text)
        if new or not self.path.is_file():
            self.columns += new
            self._rewrite()
            return
        size = self.path.stat().st_size
        try:
            with named_os_errors(self.path), open(self.path, "a", newline="") as handle:
                csv.DictWriter(handle, self.columns, restval="").writerow(text)
        except OSError:
            with contextlib.suppress(OSError), open(self.path, "r+") as handle:
                handle.truncate(size)  # no partial row stays behind (e.g. disk full)
            raise

    def _rewrite(self) -> None:
        with atomic_path(self.path) as tmp, open(tmp, "w", newline="") as handle:
            writer = csv.DictWriter(handle, self.columns, restval="")
            writer.writeheader()
            writer.writerows(self.rows)


class RunLogs:
    """``metrics.csv``, ``steps.csv`` and optional TensorBoard of one training run.

    Args:
        out: the run's output folder.
        tensorboard: log to ``out/tensorboard`` too, if ``torch.utils.tensorboard`` imports.
        enabled: False reads and writes nothing (the ranks but rank 0 of a distributed run).
    """

    def __init__(self, out: Path, tensorboard: bool, enabled: bool = True):
        self.enabled = enabled
        self.epochs = CsvLog(Path(out) / EPOCHS_CSV, "epoch") if enabled else None
        self.steps = CsvLog(Path(out) / STEPS_CSV, "step") if enabled else None
        self.writer = _tensorboard(Path(out) / TENSORBOARD_DIR) if tensorboard and enabled else None

    def resume_at(self, epoch: int, step: int) -> None:
        """Cut both logs back to a resumed checkpoint: rows after ``epoch`` and ``step`` are dropped."""
        if self.enabled:
            self.epochs.truncate(epoch)
            self.steps.truncate(step)

    def step(self, row: Mapping[str, object]) -> None:
        """Log one optimisation step's row (to ``steps.csv`` and TensorBoard)."""
        if self.enabled:
            self.steps.append(row)
            self._scalars("train_step", row, int(row["step"]), skip=("step", "epoch"))

    def epoch(self, row: Mapping[str, object]) -> None:
        """Log one epoch's row (to ``metrics.csv`` and TensorBoard)."""
        if self.enabled:
            self.epochs.append(row)
            self._scalars("epoch", row, int(row["epoch"]), skip=("epoch",))

    def _scalars(self, prefix: str, row: Mapping[str, object], step: int, skip: Iterable[str]) -> None:
        if self.writer is None:
            return
        for k, v in row.items():
            if k not in skip and isinstance(v, (int, float)) and not isinstance(v, bool):
                self.writer.add_scalar(f"{prefix}/{k}", v, step)

    def close(self) -> None:
        """Close the TensorBoard writer, if any."""
        if self.writer is not None:
            self.writer.close()


def _tensorboard(path: Path) -> Optional[object]:
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # tensorboard is optional, never a dependency
        print("note: TensorBoard is not installed; logging to CSV only (pip install tensorboard)", file=sys.stderr)
        return None
    return SummaryWriter(str(path))
