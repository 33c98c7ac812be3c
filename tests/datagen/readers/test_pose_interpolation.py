"""Slerp, poses between trajectory entries, and nearest times (datagen/readers/pose_interpolation.py)."""

from __future__ import annotations

import math

import numpy as np

from datagen.readers.pose_interpolation import interpolate_pose, nearest_time, slerp
from datagen.readers.poses import TumTrajectory

Z90 = np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def trajectory(stamps, positions, quaternions) -> TumTrajectory:
    n = len(stamps)
    return TumTrajectory(None, np.array(stamps, float), np.array(positions, float), np.array(quaternions), np.arange(n))


def test_slerp_halfway_is_half_the_angle_and_takes_the_short_way():
    half = slerp(IDENTITY, Z90, 0.5)  # 45 degrees about z: (0, 0, sin 22.5, cos 22.5)
    assert np.allclose(half, [0, 0, 0.38268343, 0.92387953])
    assert np.allclose(slerp(IDENTITY, -Z90, 0.5), half)  # -q is the same rotation
    assert np.allclose(slerp(IDENTITY, Z90, 0.0), IDENTITY) and np.allclose(slerp(IDENTITY, Z90, 1.0), Z90)
    assert np.allclose(slerp(Z90, Z90, 0.3), Z90)  # equal rotations: the linear branch


def test_interpolate_pose_between_entries_and_none_outside():
    t = trajectory([1.0, 2.0, 5.0], [[0, 0, 0], [2, 4, 6], [0, 0, 0]], [IDENTITY, Z90, IDENTITY])
    mid = interpolate_pose(t, 1.5, max_gap=1.0)
    assert np.allclose(mid[:3, 3], [1, 2, 3])
    c = math.cos(math.pi / 4)
    assert np.allclose(mid[:3, :3], [[c, -c, 0], [c, c, 0], [0, 0, 1]])  # 45 degrees
    assert np.array_equal(interpolate_pose(t, 2.0, max_gap=1.0), t.matrix(1))  # an entry's own time: as read
    assert interpolate_pose(t, 0.5, 1.0) is None and interpolate_pose(t, 5.5, 1.0) is None  # outside
    assert interpolate_pose(t, 3.0, max_gap=1.0) is None  # between 2.0 and 5.0: a 3 s gap
    assert interpolate_pose(t, 3.0, max_gap=3.0) is not None


def test_nearest_time_prefers_the_earlier_of_two():
    stamps = np.array([1.0, 2.0, 4.0])
    assert [nearest_time(stamps, x) for x in (0.0, 1.4, 1.5, 1.6, 3.0, 9.0)] == [0, 0, 0, 1, 1, 2]
