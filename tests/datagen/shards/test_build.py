"""datagen.shards.build: the plan, atomic and resumable builds, bad input."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from helpers.fakes import write_kitti
from helpers.shard_fakes import fake_dataset, write_masks
from PIL import Image

from datagen.config import load_pipeline_config
from datagen.errors import DatasetError
from datagen.shards import build, build_shards, plan_build
from monorec import data as contract
from monorec.files import sha256_file

TINY = ["data.target_size=[32,64]", "shards.samples_per_shard=2"]
FRAMES = range(7)  # samples 1..5 -> shards of 2, 2, 1


@pytest.fixture
def setup(tmp_path):
    root = fake_dataset(tmp_path, FRAMES, gt=(1, 2, 3))
    masks = write_masks(tmp_path / "masks", "00", FRAMES, moving=(3,))
    return root, masks, load_pipeline_config(None, TINY), tmp_path / "shards"


def _hashes(out):
    return {p.name: sha256_file(p) for p in sorted(out.glob("shard-*.h5"))}


def test_build_and_manifest(setup):
    root, masks, cfg, out = setup
    s = build_shards(root, ["00"], cfg, out, masks)
    assert (s.shards, s.samples, s.moving_samples) == (3, 5, 1) and len(s.rebuilt) == 3
    m = json.loads((out / "manifest.json").read_text())
    assert [x["frame_id"] for x in m["samples"]] == [1, 2, 3, 4, 5]
    assert [(x["shard"], x["index"]) for x in m["samples"]][2:4] == [("shard-00001.h5", 0), ("shard-00001.h5", 1)]
    assert {x["file"]: x["sha256"] for x in m["shards"]} == _hashes(out)
    assert [x["samples"] for x in m["shards"]] == [2, 2, 1]
    moving = [x for x in m["samples"] if x["moving"]]
    assert [x["frame_id"] for x in moving] == [3] and moving[0]["moving_pixels"] > 0
    assert all(x["image_pixels"] == 32 * 64 for x in m["samples"])
    assert m["layout"]["gt_depth"] and not m["layout"]["sparse_depth"] and m["layout"]["masks"]
    assert m["targets"]["gt_depth_samples"] == 3 and m["source"]["masks"] == str(masks.resolve())
    assert m["sequences"][0] == {
        "name": "00",
        "id": 0,
        "frames": 7,
        "samples": 5,
        "moving_samples": 1,
        "stereo": True,
        "moving_flag_source": "index_mask.json",
    }
    assert m["config"]["data"]["target_size"] == [32, 64]


def test_resume_rebuilds_only_missing_shards_identically(setup):
    root, masks, cfg, out = setup
    build_shards(root, ["00"], cfg, out, masks)
    before = _hashes(out)
    (out / "shard-00001.h5").unlink()
    (out / ".shard-00002.h5.999.deadbeef.tmp").write_bytes(b"half a shard")  # a killed writer's leftover
    s = build_shards(root, ["00"], cfg, out, masks)
    assert s.rebuilt == ("shard-00001.h5",) and s.reused == ("shard-00000.h5", "shard-00002.h5")
    assert _hashes(out) == before  # same samples, same bytes
    assert sorted(p.name for p in out.iterdir()) == [
        "manifest.json",
        "shard-00000.h5",
        "shard-00001.h5",
        "shard-00002.h5",
    ]


def test_interrupted_build_leaves_nothing_half_done(setup, monkeypatch):
    root, masks, cfg, out = setup
    real = build.build_sample
    calls = {"n": 0}

    def dies_on_third(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # as a kill mid-shard
        return real(*args, **kwargs)

    monkeypatch.setattr(build, "build_sample", dies_on_third)
    with pytest.raises(KeyboardInterrupt):
        build_shards(root, ["00"], cfg, out, masks)
    assert sorted(p.name for p in out.iterdir()) == ["shard-00000.h5"]  # no manifest, no temp, no half shard
    monkeypatch.setattr(build, "build_sample", real)
    s = build_shards(root, ["00"], cfg, out, masks)
    assert s.reused == ("shard-00000.h5",) and s.rebuilt == ("shard-00001.h5", "shard-00002.h5")


def test_corrupt_shard_is_rebuilt_when_the_manifest_knows_its_hash(setup):
    root, masks, cfg, out = setup
    build_shards(root, ["00"], cfg, out, masks)
    before = _hashes(out)
    path = out / "shard-00000.h5"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    s = build_shards(root, ["00"], cfg, out, masks)
    assert s.rebuilt == ("shard-00000.h5",) and _hashes(out) == before


def test_changed_inputs_and_config_rebuild_what_they_affect(setup):
    root, masks, cfg, out = setup
    build_shards(root, ["00"], cfg, out, masks)
    img = root / "sequences/00/image_2/000005.png"  # only in the last sample (frame 5's keyframe)
    Image.fromarray(np.zeros((40, 100, 3), np.uint8)).save(img)
    os.utime(img, ns=(1, 1))
    s = build_shards(root, ["00"], cfg, out, masks)
    assert s.rebuilt == ("shard-00001.h5", "shard-00002.h5")  # frame 5 is t+1 of sample 4 too
    s = build_shards(root, ["00"], load_pipeline_config(None, TINY[:1] + ["shards.samples_per_shard=3"]), out, masks)
    assert s.rebuilt == ("shard-00000.h5", "shard-00001.h5") and sorted(_hashes(out)) == list(s.rebuilt)


def test_missing_mask_names_the_first_missing_file(setup):
    root, masks, cfg, out = setup
    (masks / "sequences/00/mvobj_mask/000002.npy").unlink()
    (masks / "sequences/00/mvobj_mask/000004.npy").unlink()
    with pytest.raises(DatasetError, match="000002.npy"):
        build_shards(root, ["00"], cfg, out, masks)
    assert not out.exists()


def test_no_masks_and_no_depth_still_builds(tmp_path):
    root = fake_dataset(tmp_path, range(4))
    s = build_shards(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "out", None)
    m = contract.load_manifest(tmp_path / "out")
    assert s.samples == 2 and not m["layout"]["masks"] and "all zeros" in m["targets"]["note"]
    assert contract.MVOBJ_MASK not in m["layout"]["datasets"] and m["sequences"][0]["moving_flag_source"] is None


def test_monocular_builds_without_stereo_view(tmp_path):
    root = fake_dataset(tmp_path, range(4), stereo=False)
    build_shards(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "out", None)
    m = contract.load_manifest(tmp_path / "out")
    assert m["source"]["stereo"] is False and "stereo" not in m["layout"]["views"]
    assert m["layout"]["datasets"]["images"]["shape"] == [3, 3, 32, 64]


def test_mixed_stereo_and_monocular_refused(tmp_path):
    root = write_kitti(tmp_path / "ds", seq="00", frames=range(3))
    write_kitti(root, seq="01", frames=range(3), stereo=False)
    with pytest.raises(DatasetError, match="01 are monocular"):
        plan_build(root, ["00", "01"], load_pipeline_config(None, TINY), tmp_path / "out", None)


def test_no_samples_refused(tmp_path):
    root = write_kitti(tmp_path / "ds", frames=(0, 2, 4))
    with pytest.raises(DatasetError, match="no keyframe has all its 2 temporal frames"):
        plan_build(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "out", None)


def test_two_sequences_in_order(tmp_path):
    root = write_kitti(tmp_path / "ds", seq="07", frames=range(4))
    write_kitti(root, seq="03", frames=range(3), seed=5)
    plan = plan_build(root, ["07", "03"], load_pipeline_config(None, TINY), tmp_path / "out", None)
    assert [(k.sequence, k.frame_id) for k in plan.samples] == [("07", 1), ("07", 2), ("03", 1)]
    assert [len(t.samples) for t in plan.tasks] == [2, 1] and plan.tasks[1].sequences == ("07", "03")


def test_failed_shards_are_reported_after_the_others_finish(setup, monkeypatch):
    import concurrent.futures as cf

    root, masks, cfg, out = setup
    real = build.build_sample

    def fails_on_frame_3(reader, frame_id, *args, **kwargs):
        if frame_id == 3:
            raise RuntimeError("disk hiccup")
        return real(reader, frame_id, *args, **kwargs)

    monkeypatch.setattr(build, "build_sample", fails_on_frame_3)
    with cf.ThreadPoolExecutor(2) as pool, pytest.raises(build.ShardBuildError, match="1 of 3 shards failed") as err:
        build_shards(root, ["00"], cfg, out, masks, executor=pool)
    assert "shard-00001.h5: RuntimeError: disk hiccup" in str(err.value)
    assert sorted(p.name for p in out.iterdir()) == ["shard-00000.h5", "shard-00002.h5"]

    def bad_input(reader, frame_id, *args, **kwargs):
        raise DatasetError("cannot decode image", root / "x.png")

    monkeypatch.setattr(build, "build_sample", bad_input)
    with cf.ThreadPoolExecutor(1) as pool, pytest.raises(DatasetError, match="x.png: cannot decode"):
        build.run_plan(plan_build(root, ["00"], cfg, out, masks), pool, force=True, fail_fast=True)
