"""The small-movers scenario (issue 26): far oncoming cars, crossing pedestrians, parked objects beside them.

Checked on the scenes (sizes and visibility from the placement's image
model, which the renderer matches within about 15%) for 16 and 24 frames,
and on one written sequence; the default scenario keeps its objects and its
instances.json keys.
"""

import json

import numpy as np
import pytest

from datagen.cli.synth import SCENARIO_NAMES
from datagen.synth import synthesize
from datagen.synth.apparent_size import ImageTrack
from datagen.synth.params import (
    DEFAULT_PARAMS,
    HARD_CASES,
    SCENARIOS,
    SMALL_MOVER_CASES,
    SMALL_MOVERS_PARAMS,
)
from datagen.synth.placement import CameraTrack
from datagen.synth.scene import build_scene

SIZE = (256, 512)  # the sizes of the issue are at 256 x 512
SCENES = [(seed, frames) for seed in (0, 1, 2) for frames in (16, 24)]


@pytest.fixture(scope="module")
def scenes():
    cache = {}

    def get(seed, frames, params=SMALL_MOVERS_PARAMS):
        key = (seed, frames, params)
        if key not in cache:
            scene = build_scene(seed, frames, SIZE, params)
            cache[key] = (scene, CameraTrack.from_poses(scene.street_from_world[None] @ scene.poses))
        return cache[key]

    return get


def _with(scene, case):
    return [o for o in scene.objects if case in o.roles]


def _seen(obj, scene, camera):
    track = ImageTrack(obj, scene.frames, camera)
    return track.visible(scene.objects), track.projected


def test_scenarios_are_named_alike_in_the_cli():
    assert tuple(SCENARIOS) == SCENARIO_NAMES and SCENARIOS["default"] is DEFAULT_PARAMS


@pytest.mark.parametrize("seed, frames", SCENES)
def test_far_oncoming_car(scenes, seed, frames):
    scene, camera = scenes(seed, frames)
    (car,) = _with(scene, "far_oncoming")
    assert car.is_car and car.motion == "oncoming" and 0.6 <= car.speed <= 1.3 and car.vz < 0
    visible, projected = _seen(car, scene, camera)
    # Largest at the last frame, 800-1,500 pixels at 256 x 512 and really seen there.
    assert int(np.argmax(visible)) == frames - 1 and 800 <= visible[-1] <= 1500, visible
    assert 2 * np.sum(visible < projected / 2) <= frames, (visible, projected)
    # Far over the whole sequence: its nearest depth at the end is more than 20 m.
    ahead = car.positions(np.arange(frames))[:, 1] - camera.z[:frames]
    assert (ahead > 20).all() and ahead[0] > ahead[-1] + frames


@pytest.mark.parametrize("seed, frames", SCENES)
def test_crossing_pedestrians(scenes, seed, frames):
    scene, camera = scenes(seed, frames)
    walkers = _with(scene, "crossing_pedestrian")
    assert len(walkers) == 2
    street = scene.street
    for ped in walkers:
        assert not ped.is_car and ped.motion == "crossing" and 0.1 <= ped.speed <= 0.15 and ped.vz == 0
        x = ped.positions(np.arange(frames))[:, 0]
        assert (x > street.kerb_left).all() and (x < street.kerb_right).all()  # on the road throughout
        visible, projected = _seen(ped, scene, camera)
        assert 300 <= visible[-1] <= 600 and 2 * np.sum(visible < projected / 2) <= frames, visible


@pytest.mark.parametrize("seed, frames", SCENES)
def test_parked_objects_beside_the_movers(scenes, seed, frames):
    scene, camera = scenes(seed, frames)
    beside = _with(scene, "parked_beside_mover")
    cars = [o for o in beside if o.is_car]
    peds = [o for o in beside if not o.is_car]
    assert len(cars) == 1 and len(peds) == 2 and all(not o.moving for o in beside)
    (mover,) = _with(scene, "far_oncoming")
    mover_z = mover.positions(np.arange(frames))[:, 1]
    assert cars[0].x0 < scene.street.centre_line - scene.params.lane_width_m  # at the left kerb
    assert np.abs(mover_z - cars[0].z0).min() < 3.0 + 12.0  # level with it at some frame, or the nearest free spot
    order = [o for o in scene.objects if set(o.roles) & {"crossing_pedestrian", "parked_beside_mover"}]
    for walker, ped in zip(order[1::2], order[2::2]):  # each walker, then the one standing beside it
        assert "crossing_pedestrian" in walker.roles and ped in peds
        behind = (walker.x0 - ped.x0) * np.sign(walker.vx)  # where it came from, never in its path
        assert 1.2 <= behind <= 2.5 and abs(ped.z0 - walker.z0) <= 0.5


@pytest.mark.parametrize("seed", [0, 1])
def test_the_hard_cases_of_a_seed_stay_as_they_are(scenes, seed):
    default, _ = scenes(seed, 16, DEFAULT_PARAMS)
    movers, _ = scenes(seed, 16)

    def hard(scene):
        return [
            (o.roles, o.x0, o.z0, o.vx, o.vz, o.yaw, o.boxes, o.colour)
            for o in scene.objects
            if set(o.roles) & set(HARD_CASES)
        ]

    assert hard(default) == hard(movers)
    assert not any(set(o.roles) & set(SMALL_MOVER_CASES) for o in default.objects)


def test_written_sequence_names_the_cases(tmp_path):
    result = synthesize(tmp_path, frames=16, seed=3, size=(128, 256), scenario="small-movers")
    table = json.loads((tmp_path / "gt/00/instances.json").read_text())
    assert table["generator"]["scenario"] == "small-movers" and result.scenario == "small-movers"
    assert list(table["hard_cases"]) == [*HARD_CASES, *SMALL_MOVER_CASES]
    assert [len(result.hard_cases[c]) for c in SMALL_MOVER_CASES] == [1, 2, 3]
    records = {r["id"]: r for r in table["instances"]}
    for case in ("far_oncoming", "crossing_pedestrian"):
        for track in result.hard_cases[case]:
            pixels = np.array(records[track]["pixels"])
            assert records[track]["state"] == "moving"
            assert 2 * np.sum(pixels == 0) <= len(pixels) and pixels[-1] == pixels.max() > 0, pixels
    for track in result.hard_cases["parked_beside_mover"]:
        assert records[track]["state"] == "parked" and max(records[track]["pixels"]) > 0


def test_default_table_keeps_its_keys(synth_run):
    _, files = synth_run(0)
    table = files.table()
    assert list(table["hard_cases"]) == list(HARD_CASES) and "scenario" not in table["generator"]


def test_unknown_scenario_is_refused_before_writing(tmp_path):
    with pytest.raises(ValueError, match="scenario must be one of default, small-movers"):
        synthesize(tmp_path / "out", frames=3, seed=0, size=(64, 128), scenario="rush-hour")
    assert not (tmp_path / "out").exists()
