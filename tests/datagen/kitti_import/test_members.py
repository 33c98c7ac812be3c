"""datagen.kitti_import.members: the archive's names checked (zip slip, layout) and mapped, before any write."""

import pytest
from helpers.depth_archives import DRIVE_00, DRIVE_07, DRIVE_08, UNKNOWN_DRIVE, member_name, mixed_members

from datagen.errors import DatasetError
from datagen.kitti_import.members import DepthCopy, check_member_names, is_unsafe_name, parse_member, plan_import

ARCHIVE = "data_depth_annotated.zip"


def test_a_member_name_gives_part_drive_camera_and_raw_frame():
    m = parse_member("val/2011_09_30_drive_0028_sync/proj_depth/groundtruth/image_03/0000001100.png")
    assert (m.part, m.drive, m.camera, m.raw_frame) == ("val", DRIVE_08, "3", 1100)


@pytest.mark.parametrize(
    "name",
    [
        "train/2011_09_30_drive_0028_sync/proj_depth/velodyne_raw/image_02/0000001100.png",  # data_depth_velodyne
        "train/2011_09_30_drive_0028_sync/proj_depth/groundtruth/image_02/000001100.png",  # 9 digits
        "train/2011_09_30_drive_0028_sync/proj_depth/groundtruth/image_01/0000001100.png",
        "test/2011_09_30_drive_0028_sync/proj_depth/groundtruth/image_02/0000001100.png",
        "train/2011_09_30_drive_0028_sync/proj_depth/groundtruth/image_02/0000001100.jpg",
        "train/2011_09_30_drive_0028/proj_depth/groundtruth/image_02/0000001100.png",  # no _sync
        "sequences/07/image_depth_annotated/000005.png",
    ],
)
def test_names_of_another_layout_do_not_parse(name):
    assert parse_member(name) is None


@pytest.mark.parametrize(
    "name",
    ["../x.png", "train/../../etc/passwd", "/etc/passwd", "\\evil.png", "C:evil.png", "a\\..\\b.png", "a/x\x00.png"],
)
def test_names_that_leave_the_folder_are_unsafe(name):
    assert is_unsafe_name(name)


@pytest.mark.parametrize("name", [member_name("train", DRIVE_07, 5), "train/", "..foo/x.png", "a/b..c"])
def test_ordinary_names_are_safe(name):
    assert not is_unsafe_name(name)


def test_the_plan_maps_both_parts_and_skips_and_counts_the_rest():
    plan = plan_import(mixed_members(), ARCHIVE)
    assert plan.copies == [
        DepthCopy(member_name("train", DRIVE_08, 1100), "train", "08", 0),
        DepthCopy(member_name("train", DRIVE_08, 1101), "train", "08", 1),
        DepthCopy(member_name("train", DRIVE_08, 5170), "train", "08", 4070),
        DepthCopy(member_name("train", DRIVE_00, 5), "train", "00", 5),
        DepthCopy(member_name("train", DRIVE_00, 6), "train", "00", 6),
        DepthCopy(member_name("val", DRIVE_07, 5), "val", "07", 5),
        DepthCopy(member_name("val", DRIVE_07, 6), "val", "07", 6),
        DepthCopy(member_name("val", DRIVE_07, 7), "val", "07", 7),
    ]
    assert plan.members == 14
    assert plan.other_camera == 2  # image_03 of 08 and 07; the unknown drive's counts with its drive
    assert plan.outside_range == {"08": [1099, 5171]}
    assert plan.unknown_drives == {UNKNOWN_DRIVE: 2}


def test_directory_entries_are_allowed():
    names = ["train/", f"train/{DRIVE_07}_sync/", member_name("train", DRIVE_07, 5)]
    assert [m.raw_frame for m in check_member_names(names, ARCHIVE)] == [5]


def test_an_unsafe_name_is_refused_first_naming_it():
    names = ["README.txt", member_name("train", DRIVE_07, 5), "train/../../../outside.png"]
    with pytest.raises(DatasetError, match=r"'train/\.\./\.\./\.\./outside\.png' would leave the dataset folder"):
        check_member_names(names, ARCHIVE)


def test_a_member_of_another_layout_is_refused_naming_it():
    names = [member_name("train", DRIVE_07, 5), "train/README.txt"]
    with pytest.raises(
        DatasetError, match=r"data_depth_annotated\.zip: member 'train/README\.txt' is not in the layout"
    ):
        check_member_names(names, ARCHIVE)


def test_the_velodyne_archive_is_refused():
    names = [member_name("train", DRIVE_07, 5).replace("groundtruth", "velodyne_raw")]
    with pytest.raises(DatasetError, match="velodyne_raw.*is not in the layout"):
        plan_import(names, ARCHIVE)


def test_an_archive_of_folders_only_is_refused():
    with pytest.raises(DatasetError, match="no annotated depth PNGs"):
        plan_import(["train/", "val/"], ARCHIVE)


@pytest.mark.parametrize(
    "names",
    [
        [member_name("train", DRIVE_07, 5), member_name("train", DRIVE_07, 5)],
        [member_name("train", DRIVE_07, 5), member_name("val", DRIVE_07, 5)],
    ],
)
def test_two_members_for_one_odometry_file_are_refused(names):
    with pytest.raises(DatasetError, match="would both be frame 5 of sequence 07"):
        plan_import(names, ARCHIVE)
