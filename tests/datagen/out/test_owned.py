"""OUT's own folders and files (datagen/out/owned.py): symlinks, temporary files, strays, protected output paths."""

from __future__ import annotations

import pytest

from base.files import temp_path_for
from datagen.out import names
from datagen.out.owned import (
    OutputPathError,
    SymlinkedFolderError,
    check_not_symlinked,
    check_output_path,
    is_own_file,
    remove_own_temp_files,
    stray_files,
)
from workflows.cache import DEFAULT_WORK_DIR


def test_the_work_dir_name_is_the_engines():
    assert names.WORK_DIR_NAME == DEFAULT_WORK_DIR


def test_a_symlinked_owned_folder_is_refused_and_a_symlinked_sequence_folder_is_followed(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    (out / "sequences").mkdir(parents=True)
    (out / "sequences" / "00").symlink_to(elsewhere)  # the user's link above the owned folders
    check_not_symlinked(out, ["00"], names.work_dir_path(out))
    (elsewhere / "aux").symlink_to(tmp_path)
    with pytest.raises(SymlinkedFolderError, match="aux is a symlink"):
        check_not_symlinked(out, ["00"], names.work_dir_path(out))
    (elsewhere / "aux").unlink()
    names.work_dir_path(out).symlink_to(elsewhere)
    with pytest.raises(SymlinkedFolderError, match=r"\.work is a symlink"):
        check_not_symlinked(out, ["00"], names.work_dir_path(out))
    check_not_symlinked(out, ["00"], tmp_path / "cache")  # a workflow.work_dir elsewhere: OUT/.work is not used


def test_only_the_projects_temporary_files_in_its_places_are_removed(tmp_path):
    out = tmp_path
    seq = names.sequence_dir(out, "00")
    (seq / "image_2").mkdir(parents=True)
    names.mask_dir(out, "00").mkdir()
    ours = [
        temp_path_for(names.mask_path(out, "00", 3)),
        temp_path_for(names.index_mask_path(out, "00")),
        temp_path_for(names.summary_path(out)),
    ]
    users = [out / ".notes.tmp", seq / "image_2" / ".notes.tmp", temp_path_for(seq / "image_2" / "000000.png")]
    users.append(temp_path_for(out / "mine.txt"))  # the project's pattern, but not a name OUT writes there
    for path in ours + users:
        path.write_bytes(b"x")
    assert remove_own_temp_files(out, ["00"]) == len(ours)
    assert not any(p.exists() for p in ours) and all(p.exists() for p in users)


def test_stray_files_are_those_the_record_does_not_list(tmp_path):
    names.mask_dir(tmp_path, "00").mkdir(parents=True)
    for f in (0, 1):
        names.mask_path(tmp_path, "00", f).write_bytes(b"m")
    (names.mask_dir(tmp_path, "00") / "notes.txt").write_text("mine")
    (names.sequence_dir(tmp_path, "00") / "calib.txt").write_text("a dataset file, not in an owned folder")
    recorded = {"sequences/00/mvobj_mask/000000.npy": {}}
    assert stray_files(tmp_path, recorded) == [
        "sequences/00/mvobj_mask/000001.npy",
        "sequences/00/mvobj_mask/notes.txt",
    ]


@pytest.mark.parametrize(
    "name, stage, allowed, refused",
    [
        ("report.html", None, (), True),
        ("sequences/00/mvobj_mask/000003.npy", None, (), True),
        ("sequences/00/index_mask.json", None, (), True),
        (".work/00/x.npz", None, (), True),
        ("cloud.ply", "pointcloud", (), False),  # the command's own earlier output
        ("cloud.ply", "report", (), True),
        ("evaluation.json", "report-command", ("evaluation.json",), False),
        ("sub/cloud.ply", None, (), False),
    ],
)
def test_output_paths_over_outs_own_files_are_refused(tmp_path, name, stage, allowed, refused):
    recorded = {} if stage is None else {name: {"stage": stage}}
    path = tmp_path / name
    if refused:
        with pytest.raises(OutputPathError, match="one of OUT's own files"):
            check_output_path(tmp_path, path, "--out", recorded, own_stage="pointcloud", allowed=allowed)
    else:
        check_output_path(tmp_path, path, "--out", recorded, own_stage="pointcloud", allowed=allowed)
    with pytest.raises(OutputPathError, match="is a folder"):
        check_output_path(tmp_path, tmp_path, "--out", recorded)


def test_only_files_in_the_projects_places_may_be_deleted():
    own = ["summary.json", "sequences/00/index_mask.json", "sequences/00/mvobj_mask/000001.npy", "sequences/0/aux/x"]
    others = ["sequences/00/image_2/000000.png", "calib.txt", "../x", "sequences/00/mvobj_mask/../../../x", "/etc/x"]
    others.append("sequences/00/mvobj_mask")  # the folder itself
    assert all(is_own_file(n) for n in own) and not any(is_own_file(n) for n in others)
