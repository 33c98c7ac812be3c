"""``datagen pointcloud`` never writes over OUT's own files, refuses non-finite options, and its cloud goes stale.

On a copy of the small build-masks run (5 frames, 64 x 128): ``--out`` or
``--preview`` naming one of OUT's files (a mask, the report, the summary) is
exit code 2 with the file unchanged; ``--voxel inf`` and the like are exit
code 2 before any work; the report shows a cloud only under the run it was
made from.
"""

from __future__ import annotations

import re
import shutil

import pytest
from helpers.mask_cli import build

from datagen.cli import main

SEQ = "00"
B_CONFIG = ["--set", "match.moving_ratio_threshold=0.01"]  # another config: other masks


@pytest.fixture
def out(small_masks, tmp_path):
    """A private copy of the small run (stage cache included)."""
    return shutil.copytree(small_masks, tmp_path / "masks")


def pointcloud(dataset, masks, ply, *extra) -> int:
    argv = ["pointcloud", "--dataset", str(dataset), "--sequences", SEQ, "--masks", str(masks), "--out", str(ply)]
    return main(argv + [str(e) for e in extra])


@pytest.mark.parametrize(
    "option, name",
    [
        ("--out", f"sequences/{SEQ}/mvobj_mask/000003.npy"),
        ("--out", "report.html"),
        ("--preview", "summary.json"),
        ("--out", "record.json"),
    ],
)
def test_an_output_over_one_of_outs_files_is_refused_and_the_file_unchanged(
    small_synth, out, tmp_path, capsys, option, name
):
    before = (out / name).read_bytes()
    paths = {"--out": tmp_path / "c.ply", "--preview": tmp_path / "c.png", option: out / name}
    argv = [paths["--out"]] + (["--preview", paths["--preview"]] if option == "--preview" else [])
    assert pointcloud(small_synth, out, *argv) == 2
    assert f"{option} {out / name} is one of OUT's own files" in capsys.readouterr().err
    assert (out / name).read_bytes() == before


def test_a_cloud_written_into_out_may_be_written_again(small_synth, out, capsys):
    assert pointcloud(small_synth, out, out / "cloud.ply") == 0
    assert pointcloud(small_synth, out, out / "cloud.ply") == 0  # its own earlier output, not one of OUT's files


@pytest.mark.parametrize("extra", [["--voxel", "inf"], ["--max-depth", "inf"], ["--min-depth", "nan"]])
def test_non_finite_options_are_refused_before_any_work(small_synth, out, tmp_path, capsys, extra):
    assert pointcloud(small_synth, out, tmp_path / "first.ply") == 0
    record = (out / "pointcloud.json").read_bytes()
    capsys.readouterr()
    assert pointcloud(small_synth, out, tmp_path / "x.ply", *extra) == 2
    assert "must be a finite number" in capsys.readouterr().err
    assert not (tmp_path / "x.ply").exists() and (out / "pointcloud.json").read_bytes() == record


def _cloud_section(out) -> str:
    page = (out / "report.html").read_text()
    return re.search(r'<section id="pointcloud">(.*?)</section>', page, re.S).group(1)


def test_the_report_shows_a_cloud_only_under_the_run_it_came_from(small_synth, out, tmp_path):
    assert pointcloud(small_synth, out, tmp_path / "c.ply", "--preview", tmp_path / "c.png") == 0
    assert 'alt="point-cloud preview"' in _cloud_section(out)
    assert build(small_synth, out, *B_CONFIG) == 0  # run B replaces run A in OUT
    section = _cloud_section(out)
    assert "stale" in section and 'alt="point-cloud preview"' not in section
    assert build(small_synth, out) == 0  # A again: the same masks the cloud was made from
    assert 'alt="point-cloud preview"' in _cloud_section(out)
