"""The run's report files in OUT: the engine's ``run-report.json`` (read back) and the page ``report.html``.

``build-masks`` has the engine write its run report (:class:`workflows.RunReport`)
at :func:`datagen.out.names.run_report_path`; the page is rendered by
:mod:`datagen.report` and written here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from base import write_text_atomic
from datagen.out.json_text import read_json
from datagen.out.names import report_page_path, run_report_path


def read_run_report(out: Path) -> Optional[dict]:
    """``OUT/run-report.json`` as plain data, None when there is none.

    Raises:
        ValueError: the file is not valid JSON (the message names it).
    """
    path = run_report_path(out)
    return read_json(path, "run report") if path.is_file() else None


def write_report_page(out: Path, html: str) -> Path:
    """Write the rendered page as ``OUT/report.html`` (atomically); returns its path."""
    return write_text_atomic(report_page_path(out), html)
