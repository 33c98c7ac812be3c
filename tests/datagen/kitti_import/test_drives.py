"""datagen.kitti_import.drives: the odometry devkit's sequence -> raw drive table and the odometry file names."""

import pytest

from datagen.kitti_import.drives import DRIVES_BY_NAME, ODOMETRY_DRIVES, odometry_file_name

# The table of issue 27 (KITTI odometry devkit readme.txt).
DEVKIT = {
    "00": ("2011_10_03_drive_0027", 0, 4540),
    "01": ("2011_10_03_drive_0042", 0, 1100),
    "02": ("2011_10_03_drive_0034", 0, 4660),
    "03": ("2011_09_26_drive_0067", 0, 800),
    "04": ("2011_09_30_drive_0016", 0, 270),
    "05": ("2011_09_30_drive_0018", 0, 2760),
    "06": ("2011_09_30_drive_0020", 0, 1100),
    "07": ("2011_09_30_drive_0027", 0, 1100),
    "08": ("2011_09_30_drive_0028", 1100, 5170),
    "09": ("2011_09_30_drive_0033", 0, 1590),
    "10": ("2011_09_30_drive_0034", 0, 1200),
}


def test_the_table_is_the_devkits():
    assert {d.sequence: (d.drive, d.first_raw, d.last_raw) for d in ODOMETRY_DRIVES} == DEVKIT
    assert len(DRIVES_BY_NAME) == len(ODOMETRY_DRIVES)  # one sequence per drive


@pytest.mark.parametrize(
    "sequence, raw, frame",
    [
        ("08", 1099, None),
        ("08", 1100, 0),
        ("08", 1101, 1),
        ("08", 5170, 4070),
        ("08", 5171, None),
        ("00", 0, 0),
        ("00", 4540, 4540),
        ("00", 4541, None),
        ("04", 271, None),
    ],
)
def test_odometry_frame_is_the_raw_frame_minus_the_first(sequence, raw, frame):
    drive = next(d for d in ODOMETRY_DRIVES if d.sequence == sequence)
    assert drive.odometry_frame(raw) == frame


def test_odometry_file_names_have_six_digits():
    assert odometry_file_name(5) == "000005.png"
    assert odometry_file_name(4070) == "004070.png"
