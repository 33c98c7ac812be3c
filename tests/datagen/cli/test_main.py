"""``datagen`` itself: the top-level help starts without the heavy libraries and says what the full parser says."""

from __future__ import annotations

import subprocess
import sys

from datagen.cli import COMMANDS, SUMMARIES, build_parser, summary_parser

HEAVY = ("torch", "torchvision", "dask", "distributed", "cv2", "h5py")


def _modules_after(call: str) -> list[str]:
    """The heavy modules loaded once ``call`` ran in a fresh interpreter (its SystemExit caught)."""
    code = (
        "import sys\nfrom datagen.cli import main\n"
        f"try:\n    {call}\nexcept SystemExit:\n    pass\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules), file=sys.stderr)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    return proc.stderr.strip().splitlines()[-1]


def test_help_imports_no_torch_nor_dask():
    assert _modules_after("main(['--help'])") == "[]"
    assert _modules_after("main([])") == "[]"


def test_the_summary_help_is_the_full_parsers(capsys):
    summary_parser().print_help()
    fast = capsys.readouterr().out
    build_parser().print_help()
    assert fast == capsys.readouterr().out
    assert list(SUMMARIES) == list(COMMANDS)


def test_no_command_prints_the_help_and_exits_2(capsys):
    from datagen.cli import main

    assert main([]) == 2
    assert "build-masks" in capsys.readouterr().out
