"""``datagen build-masks`` writes only into the folders it owns: symlinks, a dataset root as OUT, strays, damage.

Each case starts from a copy of the small run (5 frames, 64 x 128) or of its
dataset: a symlinked ``mvobj_mask/`` pointing out of OUT (exit 2, the target
untouched), ``--out`` at the dataset root with the user's ``*.tmp`` files
(kept), files in ``mvobj_mask/`` that the record does not list (kept,
reported, ignored by pointcloud), and damaged metadata files in OUT (reported
in the report, never fatal).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from helpers.dask_helpers import output_files
from helpers.mask_cli import build

from datagen.cli import main

SEQ = "00"
B_CONFIG = ["--set", "match.moving_ratio_threshold=0.01"]  # another config: other masks


def _copy(folder: Path, to: Path) -> Path:
    shutil.copytree(folder, to)  # keeps mtimes: a copied run's stage cache stays valid
    return to


def test_a_symlinked_mask_folder_pointing_out_of_out_is_refused_and_its_target_untouched(
    small_synth, small_masks, tmp_path, capsys
):
    out = _copy(small_masks, tmp_path / "out")
    masks = out / "sequences" / SEQ / "mvobj_mask"
    target = shutil.move(masks, tmp_path / "elsewhere")
    masks.symlink_to(target)
    before = {p.name: p.read_bytes() for p in Path(target).iterdir()}
    assert build(small_synth, out, *B_CONFIG) == 2
    err = capsys.readouterr().err
    assert f"{masks} is a symlink" in err and str(target) in err
    assert {p.name: p.read_bytes() for p in Path(target).iterdir()} == before


def test_out_at_the_dataset_root_keeps_the_users_tmp_files(small_synth, tmp_path):
    dataset = _copy(small_synth, tmp_path / "dataset")
    seq = dataset / "sequences" / SEQ
    users = [dataset / ".notes.tmp", seq / ".notes.tmp", seq / "image_2" / ".notes.tmp", seq / "image_2" / ".a.b.tmp"]
    for path in users:
        path.write_text("the user's")
    assert build(dataset, dataset) == 0
    assert build(dataset, dataset, *B_CONFIG) == 0  # a rerun that rewrites the masks
    assert [p for p in users if not p.is_file()] == [] and all(p.read_text() == "the user's" for p in users)
    assert len(list((seq / "mvobj_mask").glob("*.npy"))) == 5 and (seq / "index_mask.json").is_file()


def test_stray_files_in_the_mask_folder_are_kept_reported_and_ignored_by_pointcloud(
    small_synth, small_masks, tmp_path, capsys
):
    out = _copy(small_masks, tmp_path / "out")
    masks = out / "sequences" / SEQ / "mvobj_mask"
    shutil.copy(masks / "000004.npy", masks / "000010.npy")  # beyond the run's (and the dataset's) frames
    (masks / "notes.txt").write_text("mine")
    strays = [f"sequences/{SEQ}/mvobj_mask/000010.npy", f"sequences/{SEQ}/mvobj_mask/notes.txt"]
    before = output_files(out, "sequences")
    capsys.readouterr()
    assert build(small_synth, out, "--verify") == 0
    printed = capsys.readouterr().out
    assert "strays" in printed and all(name in printed for name in strays)
    assert output_files(out, "sequences") == before  # nothing deleted, nothing rewritten
    assert json.loads((out / "summary.json").read_text())["info"]["stray_files"] == strays
    page = (out / "report.html").read_text()
    assert 'id="strays"' in page and all(name in page for name in strays)
    ply = tmp_path / "cloud.ply"
    argv = ["pointcloud", "--dataset", str(small_synth), "--sequences", SEQ, "--masks", str(out), "--out", str(ply)]
    assert main(argv) == 0
    assert strays[0] in capsys.readouterr().err and ply.is_file()
    assert json.loads((out / "pointcloud.json").read_text())["frames"] == [0, 4]


def test_damaged_metadata_files_in_out_are_reported_never_fatal(small_synth, small_masks, tmp_path, capsys):
    out = _copy(small_masks, tmp_path / "out")
    evaluation = {
        "gt_format": "monorec-datagen-gt",
        "min_pixels": 1,
        "sequences": {},
        "overall": {"figures": {"precision": "high"}, "counts": {"frames": 5}},
    }
    (out / "evaluation.json").write_text(json.dumps(evaluation))
    (out / "pointcloud.json").write_text('{"schema_version": 1, "frames": 7, "options": [1]}')
    assert build(small_synth, out) == 0
    page = (out / "report.html").read_text()
    assert "evaluation.json" in page and "&#x27;high&#x27;, not a number" in page
    (out / "evaluation.json").write_text("{not json")
    (out / "pointcloud.json").write_text("{not json")
    assert build(small_synth, out) == 0
    page = (out / "report.html").read_text()
    assert "evaluation.json: not valid JSON" in page and "pointcloud.json" in page
    assert json.loads((out / "summary.json").read_text())["info"]["status"] == "ok"


def test_a_record_naming_a_users_file_never_deletes_it(small_synth, tmp_path):
    dataset = _copy(small_synth, tmp_path / "dataset")
    assert build(dataset, dataset) == 0
    image = dataset / "sequences" / SEQ / "image_2" / "000000.png"
    record = json.loads((dataset / "record.json").read_text())
    entry = dict(record["files"][f"sequences/{SEQ}/mvobj_mask/000000.npy"])  # frame 0's export owns it now
    record["files"][image.relative_to(dataset).as_posix()] = entry
    (dataset / "record.json").write_text(json.dumps(record))
    before = image.read_bytes()
    assert build(dataset, dataset) == 0  # frame 0's export runs again and no longer "writes" the image
    assert image.is_file() and image.read_bytes() == before
