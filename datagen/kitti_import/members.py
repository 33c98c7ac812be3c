"""The member names of ``data_depth_annotated.zip``: checked, mapped to odometry files, planned before any write.

The archive holds ``<part>/<drive>_sync/proj_depth/groundtruth/image_0<camera>/<raw frame:010d>.png``
with ``<part>`` ``train`` or ``val``. Every function here is pure: it sees
names only, so a bad archive (another layout, a name that would leave the
dataset folder) is refused before a file is written.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Optional, Union

from datagen.errors import DatasetError
from datagen.kitti_import.drives import DRIVES_BY_NAME

LEFT_CAMERA = "2"  # image_02, the left colour camera: the odometry layout's image_2
MEMBER_PATTERN = re.compile(
    r"(?P<part>train|val)/(?P<drive>\d{4}_\d\d_\d\d_drive_\d{4})_sync/proj_depth/groundtruth/"
    r"image_0(?P<camera>[23])/(?P<raw_frame>\d{10})\.png"
)
EXPECTED_LAYOUT = "train|val/<date>_drive_<NNNN>_sync/proj_depth/groundtruth/image_02|image_03/<10-digit frame>.png"
DRIVE_LETTER = re.compile(r"^[A-Za-z]:")


@dataclass(frozen=True)
class DepthMember:
    """One annotated-depth PNG of the archive, by its name.

    Attributes:
        name: the member name in the archive.
        part: ``"train"`` or ``"val"``.
        drive: raw drive without ``_sync``.
        camera: ``"2"`` (left) or ``"3"`` (right).
        raw_frame: the raw drive's frame number.
    """

    name: str
    part: str
    drive: str
    camera: str
    raw_frame: int


@dataclass(frozen=True)
class DepthCopy:
    """A member to copy: its name and the odometry sequence and frame it becomes."""

    member: str
    part: str
    sequence: str
    frame: int


@dataclass
class ImportPlan:
    """What an import copies and what it skips, from the member names alone.

    Attributes:
        members: the archive's depth PNGs (file members, both cameras).
        copies: the left-camera members of known drives inside their sequence's raw frames, in archive order.
        other_camera: members of ``image_03`` (skipped: the odometry layout's GT is the left camera's).
        outside_range: sequence -> raw frames of its drive outside the sequence, skipped.
        unknown_drives: drive -> members of drives not in the odometry table, skipped.
    """

    members: int = 0
    copies: list[DepthCopy] = field(default_factory=list)
    other_camera: int = 0
    outside_range: dict[str, list[int]] = field(default_factory=dict)
    unknown_drives: dict[str, int] = field(default_factory=dict)


def is_unsafe_name(name: str) -> bool:
    r"""Whether a member name would leave the folder it is unpacked into.

    Absolute names (``/x``, ``\x``, ``C:x``), any ``..`` component (with ``/`` or
    ``\`` as separators, as unzip tools read them) and NUL bytes are unsafe.
    """
    if not name or name[0] in "/\\" or DRIVE_LETTER.match(name) or "\x00" in name:
        return True
    return ".." in re.split(r"[/\\]", name)


def parse_member(name: str) -> Optional[DepthMember]:
    """The member's part, drive, camera and raw frame, or None for a name outside the archive's layout."""
    m = MEMBER_PATTERN.fullmatch(name)
    if m is None:
        return None
    return DepthMember(name, m["part"], m["drive"], m["camera"], int(m["raw_frame"]))


def check_member_names(names: list[str], archive: Union[str, Path]) -> list[DepthMember]:
    """Parse every file member; raise on the first unsafe name, then on the first name of another layout.

    Args:
        names: the archive's member names, in archive order; directory entries
            (ending in ``/``) are only checked for safety.
        archive: the archive's path, for messages.

    Raises:
        DatasetError: an unsafe name (zip slip), a file outside the layout, or no depth PNG at all.
    """
    unsafe = next((n for n in names if is_unsafe_name(n)), None)
    if unsafe is not None:
        raise DatasetError(
            f"member name {unsafe!r} would leave the dataset folder (absolute or '..'); refused", archive
        )
    members = []
    for name in names:
        if name.endswith("/"):
            continue
        member = parse_member(name)
        if member is None:
            raise DatasetError(
                f"member {name!r} is not in the layout of KITTI's data_depth_annotated.zip ({EXPECTED_LAYOUT})",
                archive,
            )
        members.append(member)
    if not members:
        raise DatasetError(f"no annotated depth PNGs in the archive (expected {EXPECTED_LAYOUT})", archive)
    return members


def plan_import(names: Iterable[str], archive: Union[str, Path]) -> ImportPlan:
    """Map the archive's members to odometry files (:func:`check_member_names` first).

    Raises:
        DatasetError: as :func:`check_member_names`, or two members that would
            become the same odometry file.
    """
    plan = ImportPlan()
    targets: dict[tuple[str, int], str] = {}
    members = check_member_names(list(names), archive)
    plan.members = len(members)
    for member in members:
        drive = DRIVES_BY_NAME.get(member.drive)
        if drive is None:
            plan.unknown_drives[member.drive] = plan.unknown_drives.get(member.drive, 0) + 1
            continue
        if member.camera != LEFT_CAMERA:
            plan.other_camera += 1
            continue
        frame = drive.odometry_frame(member.raw_frame)
        if frame is None:
            plan.outside_range.setdefault(drive.sequence, []).append(member.raw_frame)
            continue
        key = (drive.sequence, frame)
        if key in targets:
            raise DatasetError(
                f"members {targets[key]!r} and {member.name!r} would both be frame {frame} of sequence "
                f"{drive.sequence} (a member listed twice, or a drive in both parts)",
                archive,
            )
        targets[key] = member.name
        plan.copies.append(DepthCopy(member.name, member.part, drive.sequence, frame))
    return plan
