"""The KITTI odometry devkit's table: which raw drive (and which of its frames) each odometry sequence is.

KITTI's depth benchmark names its files by raw drive and raw frame
(``2011_09_30_drive_0028_sync/.../0000001100.png``); the odometry sequences
are parts of those drives with frames numbered from 0. Sequence 08 is the
only one that starts inside its drive (raw frame 1100 is odometry frame 0);
sequence 03's drive is not in the depth benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional


@dataclass(frozen=True)
class OdometryDrive:
    """One odometry sequence as a span of a raw drive.

    Attributes:
        sequence: the odometry sequence name (``"08"``).
        drive: the raw drive name without ``_sync`` (``"2011_09_30_drive_0028"``).
        first_raw, last_raw: the raw frames of the sequence, both included;
            odometry frame = raw frame - ``first_raw``.
    """

    sequence: str
    drive: str
    first_raw: int
    last_raw: int

    def odometry_frame(self, raw_frame: int) -> Optional[int]:
        """The odometry frame of ``raw_frame``, or None outside the sequence's raw frames."""
        if self.first_raw <= raw_frame <= self.last_raw:
            return raw_frame - self.first_raw
        return None


# The devkit's mapping (readme.txt of devkit_odometry.zip); the official MonoRec script
# (data_loader/scripts/preprocess_kitti_extract_annotated_depth.py) uses the same drives.
ODOMETRY_DRIVES = (
    OdometryDrive("00", "2011_10_03_drive_0027", 0, 4540),
    OdometryDrive("01", "2011_10_03_drive_0042", 0, 1100),
    OdometryDrive("02", "2011_10_03_drive_0034", 0, 4660),
    OdometryDrive("03", "2011_09_26_drive_0067", 0, 800),
    OdometryDrive("04", "2011_09_30_drive_0016", 0, 270),
    OdometryDrive("05", "2011_09_30_drive_0018", 0, 2760),
    OdometryDrive("06", "2011_09_30_drive_0020", 0, 1100),
    OdometryDrive("07", "2011_09_30_drive_0027", 0, 1100),
    OdometryDrive("08", "2011_09_30_drive_0028", 1100, 5170),
    OdometryDrive("09", "2011_09_30_drive_0033", 0, 1590),
    OdometryDrive("10", "2011_09_30_drive_0034", 0, 1200),
)
DRIVES_BY_NAME = {d.drive: d for d in ODOMETRY_DRIVES}


def odometry_file_name(frame: int) -> str:
    """The odometry layout's file name of a frame: ``000005.png`` (6 digits)."""
    return f"{frame:06d}.png"
