"""Poses at image times between trajectory entries (linear in translation, slerp in rotation), nearest times.

TUM RGB-D's ground truth (about 100 Hz) and its images (30 Hz) have their
own clocks; the official MonoRec loader interpolates the ground truth to the
image times with the Oxford RobotCar SDK's ``interpolate_poses`` (linear
positions, shortest-path slerp of quaternions). This module does the same
with one rule for the ends: an image time outside the trajectory, or between
two entries further apart than a tolerance, has no pose (the official code
extrapolates there, or divides by zero after the last entry).
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from datagen.readers.poses import TumTrajectory, quaternion_to_matrix

# Quaternions closer than this (1 - |dot|) are interpolated linearly: slerp's sin(theta) is ~0 there.
LINEAR_BELOW = 1e-12


def slerp(q0: np.ndarray, q1: np.ndarray, fraction: float) -> np.ndarray:
    """Shortest-path spherical interpolation of unit quaternions ``(qx, qy, qz, qw)``.

    Args:
        q0: (4,) the rotation at fraction 0.
        q1: (4,) the rotation at fraction 1 (``q1`` and ``-q1`` give the same result).
        fraction: 0..1.

    Returns:
        (4,) float64 unit quaternion.
    """
    q0, q1 = np.asarray(q0, np.float64), np.asarray(q1, np.float64)
    dot = float(np.dot(q0, q1))
    if dot < 0:  # q and -q are one rotation: take the short way round
        q1, dot = -q1, -dot
    if dot > 1 - LINEAR_BELOW:
        q = q0 + fraction * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = math.acos(min(dot, 1.0))
    q = (math.sin((1 - fraction) * theta) * q0 + math.sin(fraction * theta) * q1) / math.sin(theta)
    return q / np.linalg.norm(q)


def interpolate_pose(trajectory: TumTrajectory, time: float, max_gap: float) -> Optional[np.ndarray]:
    """The (4, 4) float64 camera-to-world pose at ``time``, or None where the trajectory has none.

    At an entry's own time that entry's pose is returned as read. Between
    entries ``t0 < time < t1`` the position is ``p0 + f (p1 - p0)`` and the
    rotation ``slerp(q0, q1, f)``, ``f = (time - t0) / (t1 - t0)``.

    Args:
        trajectory: the trajectory (strictly increasing times).
        time: seconds, the trajectory's clock.
        max_gap: seconds; entries further apart than this are not interpolated between.

    Returns:
        The pose, or None when ``time`` is before the first entry, after the
        last, or inside a gap longer than ``max_gap``.
    """
    stamps = trajectory.stamps
    j = int(np.searchsorted(stamps, time, side="left"))  # first entry at or after time
    if j < len(stamps) and stamps[j] == time:
        return trajectory.matrix(j)
    if j == 0 or j == len(stamps) or stamps[j] - stamps[j - 1] > max_gap:
        return None
    t0, t1 = stamps[j - 1], stamps[j]
    fraction = (time - t0) / (t1 - t0)
    pose = np.eye(4)
    pose[:3, :3] = quaternion_to_matrix(slerp(trajectory.quaternions[j - 1], trajectory.quaternions[j], fraction))
    p0, p1 = trajectory.positions[j - 1], trajectory.positions[j]
    pose[:3, 3] = p0 + fraction * (p1 - p0)
    return pose


def nearest_time(stamps: np.ndarray, time: float) -> int:
    """Index of the entry of increasing ``stamps`` nearest to ``time``; of two equally near, the earlier."""
    j = int(np.searchsorted(stamps, time, side="left"))
    if j == len(stamps) or (j > 0 and time - stamps[j - 1] <= stamps[j] - time):
        return j - 1
    return j
