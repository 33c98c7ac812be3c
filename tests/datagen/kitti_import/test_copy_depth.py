"""datagen.kitti_import.copy_depth: the archive's bytes under the odometry names, resumable, and the summary."""

import zipfile

import pytest
from helpers.depth_archives import (
    DRIVE_07,
    MIXED_TARGETS,
    depth_png,
    files_under,
    member_name,
    mixed_members,
    write_archive,
)
from helpers.fakes import write_kitti

from datagen.errors import DatasetError
from datagen.kitti_import.copy_depth import (
    CopyCounts,
    copy_planned,
    file_matches_member,
    missing_sequences,
    open_archive,
    summarize,
)
from datagen.kitti_import.members import plan_import

FOLDER = "image_depth_annotated"


def _import(archive_path, dataset):
    with open_archive(archive_path) as archive:
        plan = plan_import(archive.namelist(), archive_path)
        counts = copy_planned(archive, plan, dataset, FOLDER)
    return plan, counts


def _expected(members):
    return {"sequences/" + target.format(folder=FOLDER): members[name] for name, target in MIXED_TARGETS.items()}


def test_every_planned_member_is_copied_byte_for_byte(tmp_path):
    members = mixed_members()
    archive = write_archive(tmp_path / "depth.zip", members)
    dataset = tmp_path / "ds"
    dataset.mkdir()
    _, counts = _import(archive, dataset)
    assert files_under(dataset) == _expected(members)
    assert counts == {"00": CopyCounts(2, 0), "07": CopyCounts(3, 0), "08": CopyCounts(3, 0)}


def test_a_rerun_leaves_what_is_there_and_replaces_other_bytes(tmp_path):
    members = mixed_members()
    archive = write_archive(tmp_path / "depth.zip", members)
    dataset = tmp_path / "ds"
    dataset.mkdir()
    _import(archive, dataset)
    changed = dataset / "sequences/07" / FOLDER / "000006.png"
    changed.write_bytes(depth_png(99))  # same size, other bytes
    missing = dataset / "sequences/08" / FOLDER / "004070.png"
    missing.unlink()
    leftover = missing.with_name(".004070.png.1234abcdef012345.tmp.png")  # a writer killed mid-file
    leftover.write_bytes(b"partial")
    _, counts = _import(archive, dataset)
    assert counts == {"00": CopyCounts(0, 2), "07": CopyCounts(1, 2, replaced=1), "08": CopyCounts(1, 2)}
    assert files_under(dataset) == _expected(members)


def test_a_file_matches_its_member_by_size_and_crc(tmp_path):
    data = depth_png(1)
    archive = write_archive(tmp_path / "depth.zip", {member_name("val", DRIVE_07, 5): data})
    info = zipfile.ZipFile(archive).infolist()[-1]
    same, other, short = tmp_path / "same.png", tmp_path / "other.png", tmp_path / "short.png"
    same.write_bytes(data)
    other.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    short.write_bytes(data[:-1])
    assert file_matches_member(same, info)
    assert not file_matches_member(other, info)
    assert not file_matches_member(short, info)


def test_a_damaged_member_stops_with_its_name_and_leaves_no_partial_file(tmp_path):
    good, bad = member_name("val", DRIVE_07, 5), member_name("val", DRIVE_07, 6)
    data = {good: depth_png(1), bad: depth_png(2)}
    archive = tmp_path / "depth.zip"
    with zipfile.ZipFile(archive, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, payload in data.items():
            zf.writestr(name, payload)
    raw = bytearray(archive.read_bytes())
    at = raw.index(data[bad]) + len(data[bad]) // 2
    raw[at] ^= 0xFF  # the stored bytes no longer match the member's CRC-32
    archive.write_bytes(bytes(raw))
    dataset = tmp_path / "ds"
    dataset.mkdir()
    with pytest.raises(DatasetError, match="member 'val/.*0000000006.png' cannot be read: Bad CRC-32"):
        _import(archive, dataset)
    assert files_under(dataset) == {f"sequences/07/{FOLDER}/000005.png": data[good]}


@pytest.mark.parametrize("content", [None, b"not a zip at all", b"PK\x03\x04 truncated"])
def test_a_missing_file_or_a_non_zip_is_refused(tmp_path, content):
    path = tmp_path / "data_depth_annotated.zip"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(DatasetError, match="not found" if content is None else "not a zip archive"):
        open_archive(path)


def test_the_summary_counts_images_without_depth(tmp_path):
    archive = write_archive(tmp_path / "depth.zip", mixed_members())
    dataset = write_kitti(tmp_path / "ds", seq="07", frames=range(10))
    plan, counts = _import(archive, dataset)
    summaries = summarize(plan, counts, dataset, FOLDER, "image_2")
    by_seq = {s.sequence: s for s in summaries}
    assert list(by_seq) == ["00", "07", "08"]
    s07 = by_seq["07"]
    assert (s07.drive, s07.parts, s07.frames) == (DRIVE_07, ("val",), (5, 6, 7))
    assert s07.images == frozenset(range(10)) and s07.without_gt == (0, 1, 2, 3, 4, 8, 9)
    assert by_seq["08"].frames == (0, 1, 4070) and by_seq["08"].images is None and by_seq["08"].without_gt == ()
    assert missing_sequences(summaries) == ["01", "02", "03", "04", "05", "06", "09", "10"]
