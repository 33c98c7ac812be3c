"""``datagen pointcloud`` on the small build-masks run: config as recorded, the stage cache, options, lock, errors.

The accuracy figures are tests/datagen/test_acceptance_pointcloud.py (256 x 512).
"""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest
from helpers.cloud_checks import read_points
from helpers.mask_cli import CONFIG, SMALL

from base.files import TEMP_FILE, sha256_file
from datagen.cli import main
from datagen.out.cloud_record import read_cloud_record
from datagen.out.lock import hold_out_lock
from datagen.out.mask_files import list_masks
from datagen.out.names import run_config_path
from datagen.out.run_config import record_config, recorded_config


@pytest.fixture
def out(small_masks, tmp_path):
    """A private copy of the small run (stage cache included): tests may change it."""
    copy = tmp_path / "masks"
    shutil.copytree(small_masks, copy)
    return copy


def pointcloud(dataset, masks, ply, *extra) -> int:
    argv = ["pointcloud", "--dataset", str(dataset), "--sequences", "00", "--masks", str(masks), "--out", str(ply)]
    return main(argv + [str(e) for e in extra])


def count(ply) -> int:
    return len(read_points(ply)[0])


def test_cloud_from_the_cached_static_depth(small_synth, out, tmp_path, capsys):
    assert pointcloud(small_synth, out, tmp_path / "c.ply", "--preview", tmp_path / "c.png") == 0
    printed = capsys.readouterr().out
    frames = len(list_masks(out, "00"))
    assert f"{frames} keyframes" in printed and f"D_t^S {frames} cached, 0 computed" in printed
    assert count(tmp_path / "c.ply") > 500 and (tmp_path / "c.png").is_file()
    record = read_cloud_record(out)
    assert record["points"] == count(tmp_path / "c.ply") and record["frame_count"] == frames
    assert record["preview"] == str((tmp_path / "c.png").resolve())
    assert not [p for p in tmp_path.iterdir() if TEMP_FILE.match(p.name)]
    recorded = json.loads((out / "record.json").read_text())["files"]  # OUT's record lists what it wrote there
    assert recorded["pointcloud.json"]["sha256"] == sha256_file(out / "pointcloud.json")
    assert recorded["report.html"]["sha256"] == sha256_file(out / "report.html") and "c.ply" not in recorded
    # The same command gives the same bytes.
    assert pointcloud(small_synth, out, tmp_path / "again.ply") == 0
    assert (tmp_path / "c.ply").read_bytes() == (tmp_path / "again.ply").read_bytes()


def test_missing_cache_entry_is_recomputed_and_cached(small_synth, out, tmp_path, capsys):
    assert pointcloud(small_synth, out, tmp_path / "before.ply") == 0
    depth_files = sorted((out / ".work" / "00" / "depth").glob("000002-*.npz"))
    assert len(depth_files) == 1
    depth_files[0].unlink()
    assert pointcloud(small_synth, out, tmp_path / "after.ply") == 0
    assert "1 computed" in capsys.readouterr().out
    assert depth_files[0].is_file()  # saved where build-masks looks for it
    assert (tmp_path / "before.ply").read_bytes() == (tmp_path / "after.ply").read_bytes()
    # A truncated entry counts as missing too (its checksum no longer matches).
    depth_files[0].write_bytes(depth_files[0].read_bytes()[:100])
    assert pointcloud(small_synth, out, tmp_path / "repaired.ply") == 0
    assert "1 computed" in capsys.readouterr().out
    assert (tmp_path / "before.ply").read_bytes() == (tmp_path / "repaired.ply").read_bytes()


def test_cache_found_where_the_recorded_work_dir_put_it(small_synth, out, tmp_path, capsys):
    elsewhere = tmp_path / "cache"
    shutil.move(out / ".work", elsewhere)
    cfg = recorded_config(out)
    record_config(out, dataclasses.replace(cfg, workflow=dataclasses.replace(cfg.workflow, work_dir=str(elsewhere))))
    assert pointcloud(small_synth, out, tmp_path / "c.ply") == 0
    assert ", 0 computed" in capsys.readouterr().out and not (out / ".work").exists()


def test_config_flags_only_for_a_folder_without_the_record(small_synth, out, tmp_path, capsys):
    # A different --config beside the record: the record wins, with a note.
    assert pointcloud(small_synth, out, tmp_path / "a.ply", "--config", CONFIG, "--set", "moving.min_votes=3") == 0
    assert "using the config recorded" in capsys.readouterr().err
    run_config_path(out).unlink()
    assert pointcloud(small_synth, out, tmp_path / "b.ply") == 2
    assert "run-config.yaml not found" in capsys.readouterr().err
    assert pointcloud(small_synth, out, tmp_path / "b.ply", "--config", CONFIG) == 2  # the default 256 x 512
    assert "config hash" in capsys.readouterr().err
    assert pointcloud(small_synth, out, tmp_path / "b.ply", "--config", CONFIG, *SMALL) == 0
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()


def test_options_select_the_pixels(small_synth, out, tmp_path, capsys):
    assert pointcloud(small_synth, out, tmp_path / "all.ply") == 0
    n = count(tmp_path / "all.ply")
    assert pointcloud(small_synth, out, tmp_path / "km.ply", "--keep-moving") == 0
    assert count(tmp_path / "km.ply") > n
    assert pointcloud(small_synth, out, tmp_path / "dil.ply", "--mask-dilate", 3) == 0
    assert count(tmp_path / "dil.ply") < n
    assert pointcloud(small_synth, out, tmp_path / "near.ply", "--max-depth", 10) == 0
    near = read_points(tmp_path / "near.ply")[0]
    assert 0 < len(near) < n
    assert pointcloud(small_synth, out, tmp_path / "roi.ply", "--roi", 0, 64, 0, 128) == 0
    assert count(tmp_path / "roi.ply") > n
    assert pointcloud(small_synth, out, tmp_path / "vox.ply", "--voxel", 2.0) == 0
    vox = read_points(tmp_path / "vox.ply")[0]
    assert len(np.unique(np.floor(vox / 2.0), axis=0)) == len(vox) < n
    assert pointcloud(small_synth, out, tmp_path / "every.ply", "--every", 2) == 0
    assert "3 keyframes" in capsys.readouterr().out  # frames 0, 2, 4 of 0-4
    assert pointcloud(small_synth, out, tmp_path / "k.ply", "--frames", "2:2") == 0
    assert "1 keyframes" in capsys.readouterr().out and json.loads((out / "pointcloud.json").read_text())["frames"] == [
        2,
        2,
    ]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--frames", "50:60"], "no keyframe"),
        (["--min-depth", "30"], "min_depth"),
        (["--every", "0"], "--every"),
        (["--mask-dilate", "-1"], "mask_dilate"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(small_synth, out, tmp_path, capsys, extra, message):
    assert pointcloud(small_synth, out, tmp_path / "x.ply", *extra) == 2
    assert message in capsys.readouterr().err and not (tmp_path / "x.ply").exists()


def test_out_or_preview_naming_a_folder_is_an_error_line(small_synth, out, tmp_path, capsys):
    folder = tmp_path / "clouds"
    folder.mkdir()
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    assert pointcloud(small_synth, out, folder) == 2
    err = capsys.readouterr().err
    assert err == f"error: --out {folder} is a folder: give the file to write, e.g. {folder / 'cloud.ply'}\n"
    assert pointcloud(small_synth, out, tmp_path / "x.ply", "--preview", folder) == 2
    err = capsys.readouterr().err
    assert err == f"error: --preview {folder} is a folder: give the file to write, e.g. {folder / 'cloud.png'}\n"
    assert list(folder.iterdir()) == [] and not (tmp_path / "x.ply").exists()
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before  # no record, report or lock left


def test_two_sequences_and_a_held_lock_are_refused(small_synth, out, tmp_path, capsys):
    argv = ["pointcloud", "--dataset", str(small_synth), "--sequences", "00", "01", "--masks", str(out)]
    assert main(argv + ["--out", str(tmp_path / "x.ply")]) == 2
    assert "one sequence per cloud" in capsys.readouterr().err
    with hold_out_lock(out):
        assert pointcloud(small_synth, out, tmp_path / "x.ply") == 2
    assert "in use by another running command" in capsys.readouterr().err and not (tmp_path / "x.ply").exists()


def test_static_depth_finds_the_files_the_engine_wrote(small_synth, small_masks):
    """StaticDepth's cache paths are the depth results build-masks recorded in its cache manifest."""
    from datagen.cloud.static_depth import StaticDepth
    from datagen.readers import open_sequence

    cfg = recorded_config(small_masks)
    reader = open_sequence(small_synth, "00", cfg.data)
    frames = tuple(list_masks(small_masks, "00"))
    depth = StaticDepth(small_synth, reader, frames, cfg, small_masks, "cpu")
    assert depth.work_dir == small_masks / ".work"  # the run's default: workflow.work_dir is null
    manifest = json.loads((depth.work_dir / "manifest.json").read_text())
    engine = {t["frame"]: t["path"] for t in manifest["tasks"] if t["stage"] == "depth"}
    assert depth.missing == 0
    assert {f: depth.path(f).relative_to(depth.work_dir).as_posix() for f in frames} == engine
    maps = depth(frames[0])
    assert maps.static.shape == (64, 128) and maps.static_valid.any() and depth.counts.cached == 1
