"""Scene layout: street, objects, hard-case placement, collisions."""

import math

import numpy as np
import pytest

from datagen.synth import objects as ob
from datagen.synth.params import (
    CLASS_CAR,
    DEFAULT_PARAMS,
    HARD_CASES,
    MOTION_CROSSING,
    MOTION_LINE_OF_SIGHT,
    MOTION_ONCOMING,
    MOTION_PARKED,
)
from datagen.synth.placement import CameraTrack
from datagen.synth.scene import build_scene
from datagen.synth.street import build_street

LAYOUT_SEEDS = range(20)


@pytest.fixture(scope="module")
def scenes():
    return {seed: build_scene(seed, 12, (64, 128)) for seed in LAYOUT_SEEDS}


def test_street_cross_section_and_intersections():
    street = build_street(np.random.default_rng(0), 30.0, DEFAULT_PARAMS)
    assert street.left.x < street.kerb_left < street.oncoming_x < 0
    assert 0 < street.kerb_right < street.right.x
    assert street.parked_x_left < street.oncoming_x and street.parked_x_right > 1.5
    first = street.intersections[0]
    lo, hi = DEFAULT_PARAMS.first_intersection_m
    assert lo <= first.mean() <= hi
    for facade in (street.left, street.right):
        assert np.all(np.diff(facade.edges) > 0)
        gaps = np.flatnonzero(facade.gap)
        assert len(gaps) == len(street.intersections)
        assert np.allclose(facade.edges[gaps], street.intersections[:, 0])
        assert np.all(facade.height[~facade.gap] >= DEFAULT_PARAMS.block_height_m[0])
    assert street.in_intersection(np.array([first.mean()])).all()


def test_scenes_are_deterministic():
    a, b = build_scene(4, 10, (64, 128)), build_scene(4, 10, (64, 128))
    assert np.array_equal(a.poses, b.poses) and a.objects == b.objects
    assert build_scene(5, 10, (64, 128)).objects != a.objects


def test_first_pose_is_identity_and_street_frame_is_consistent(scenes):
    scene = scenes[0]
    assert np.allclose(scene.poses[0], np.eye(4))
    cam = scene.camera_to_street(0)
    assert cam[1, 3] == pytest.approx(0.0)  # road at y = CAMERA_HEIGHT_M below


@pytest.mark.parametrize("seed", LAYOUT_SEEDS)
def test_every_hard_case_is_placed_once(scenes, seed):
    scene = scenes[seed]
    roles = [r for o in scene.objects for r in o.roles]
    assert sorted(set(roles)) == sorted(HARD_CASES)
    by_role = {r: o for o in scene.objects for r in o.roles}
    assert by_role["slow_oncoming"].motion == MOTION_ONCOMING
    assert 0.5 <= by_role["slow_oncoming"].speed <= 0.8
    assert by_role["near_moving"].moving and by_role["near_parked"].motion == MOTION_PARKED
    assert by_role["line_of_sight"].motion == MOTION_LINE_OF_SIGHT
    assert by_role["crossing"].motion == MOTION_CROSSING
    assert abs(by_role["crossing"].vx) > 0 and by_role["crossing"].vz == 0
    assert by_role["plain_moving"].plain and by_role["plain_moving"].moving
    assert by_role["plain_parked"].plain and not by_role["plain_parked"].moving
    assert by_role["occluded_parked"].motion == MOTION_PARKED


@pytest.mark.parametrize("seed", LAYOUT_SEEDS)
def test_objects_never_overlap_each_other_or_the_camera_car(scenes, seed):
    scene = scenes[seed]
    tracks = [ob.footprints(o, scene.frames, 0.0) for o in scene.objects]
    cam = CameraTrack.from_poses(scene.street_from_world[None] @ scene.poses)
    ego = ob.Footprints(np.stack([cam.x, cam.z - 0.75], -1), np.eye(2), np.array([0.95, 2.25]))
    for i, a in enumerate(tracks):
        assert not ob.overlap_frames(a, ego).any(), scene.objects[i]
        for j in range(i):
            assert not ob.overlap_frames(a, tracks[j]).any(), (scene.objects[i], scene.objects[j])


def test_track_ids_are_unique_and_fit_the_png_encoding(scenes):
    for scene in scenes.values():
        ids = [o.track_id for o in scene.objects]
        assert ids == list(range(1, len(ids) + 1)) and max(ids) < 1000


def test_object_pose_follows_constant_velocity_and_heading():
    boxes = ob.car_boxes(4.4, 1.8, 0.9, 0.5, 0.5, 0.05)
    car = ob.Movable(
        track_id=1,
        class_id=CLASS_CAR,
        boxes=boxes,
        x0=1.0,
        z0=10.0,
        vx=0.0,
        vz=-0.7,
        yaw=math.pi,
        motion=MOTION_ONCOMING,
        colour=(1, 0, 0),
        colour2=(0, 0, 0),
        plain=False,
        key=3,
    )
    pose = car.pose(4)
    assert np.allclose(pose[:3, 3], [1.0, 1.65, 10.0 - 2.8])
    assert np.allclose(pose[:3, 2], [0, 0, -1], atol=1e-12)  # heading -z
    assert car.speed == pytest.approx(0.7) and car.moving
    hx, hz = car.half_footprint()
    assert (hx, hz) == pytest.approx((0.9, 2.2))
