"""``datagen report`` and the report build-masks writes after every run (datagen/cli/report.py)."""

from __future__ import annotations

import json
import shutil

from base.files import sha256_file
from datagen.cli import main
from datagen.out.lock import hold_out_lock


def test_build_masks_writes_the_report_and_its_config(small_masks):
    page = (small_masks / "report.html").read_text()
    assert '<section id="stages">' in page and "no run-config.yaml" not in page
    assert (small_masks / "run-config.yaml").is_file()
    recorded = _recorded(small_masks)
    for name in ("run-config.yaml", "report.html"):  # OUT's record lists them with their bytes
        assert recorded[name]["sha256"] == sha256_file(small_masks / name)


def _recorded(out) -> dict:
    return json.loads((out / "record.json").read_text())["files"]


def test_report_with_ground_truth_saves_the_figures(small_masks, small_synth, tmp_path, capsys):
    out = tmp_path / "masks"
    shutil.copytree(small_masks, out)
    assert main(["report", str(out), "--gt", str(small_synth)]) == 0
    assert str(out / "report.html") in capsys.readouterr().out
    saved = json.loads((out / "evaluation.json").read_text())
    iou = f"{saved['overall']['figures']['iou']:.3f}"
    assert iou in (out / "report.html").read_text()
    assert main(["report", str(out)]) == 0  # later reports show the saved figures
    assert iou in (out / "report.html").read_text() and "saved in evaluation.json" in (out / "report.html").read_text()
    recorded = _recorded(out)
    for name in ("evaluation.json", "report.html"):
        assert recorded[name]["sha256"] == sha256_file(out / name)


def test_bad_input_and_a_held_lock_exit_2(small_masks, tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "no such folder" in capsys.readouterr().err
    out = tmp_path / "masks"
    shutil.copytree(small_masks, out)
    assert main(["report", str(out), "--gt", str(tmp_path / "no-gt")]) == 2
    assert "not found" in capsys.readouterr().err
    with hold_out_lock(out):
        assert main(["report", str(out)]) == 2
    assert "in use" in capsys.readouterr().err
