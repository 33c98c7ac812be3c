"""datagen.shards.build: builds on the workflow engine, resume, failures collected, the manifest last."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from helpers.fakes import write_kitti
from helpers.shard_fakes import fake_dataset, write_masks
from PIL import Image

from base.files import sha256_file
from datagen.config import load_pipeline_config
from datagen.shards import ShardBuildError, build_shards, plan_build, run_plan, shard_task
from monorec import data as contract
from workflows import ClusterOptions

TINY = ["data.target_size=[32,64]", "shards.samples_per_shard=2"]
FRAMES = range(7)  # samples 1..5 -> shards of 2, 2, 1
ENGINE_FILES = {".lock", ".work", "run-report.json"}  # the folder's lock, the engine's cache and report


@pytest.fixture
def setup(tmp_path):
    root = fake_dataset(tmp_path, FRAMES, gt=(1, 2, 3))
    masks = write_masks(tmp_path / "masks", "00", FRAMES, moving=(3,))
    return root, masks, load_pipeline_config(None, TINY), tmp_path / "shards"


def _hashes(out):
    return {p.name: sha256_file(p) for p in sorted(out.glob("shard-*.h5"))}


def _listing(out):
    return sorted(p.name for p in out.iterdir() if p.name not in ENGINE_FILES)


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
    report = json.loads((out / "run-report.json").read_text())
    assert report["status"] == "ok" and report["stages"]["shards"]["computed"] == 3


def test_resume_rebuilds_only_missing_shards_identically(setup):
    root, masks, cfg, out = setup
    build_shards(root, ["00"], cfg, out, masks)
    before = _hashes(out)
    (out / "shard-00001.h5").unlink()
    (out / ".shard-00002.h5.999.deadbeef.tmp").write_bytes(b"half a shard")  # a killed writer's leftover
    s = build_shards(root, ["00"], cfg, out, masks)
    assert s.rebuilt == ("shard-00001.h5",) and s.reused == ("shard-00000.h5", "shard-00002.h5")
    assert _hashes(out) == before  # same samples, same bytes
    assert _listing(out) == ["manifest.json", "shard-00000.h5", "shard-00001.h5", "shard-00002.h5"]


def test_an_unchanged_folder_opens_no_shard(setup, monkeypatch):
    root, masks, cfg, out = setup
    build_shards(root, ["00"], cfg, out, masks)
    build_shards(root, ["00"], cfg, out, masks)  # checks the shards it wrote last time, keeps them
    calls = []
    monkeypatch.setattr(shard_task, "existing_shard", lambda *a: calls.append(a))
    s = build_shards(root, ["00"], cfg, out, masks)
    assert s.reused == ("shard-00000.h5", "shard-00001.h5", "shard-00002.h5") and not calls  # all from the cache


def test_interrupted_build_leaves_nothing_half_done(setup, monkeypatch):
    root, masks, cfg, out = setup
    real = shard_task.build_sample
    calls = {"n": 0}

    def dies_on_third(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # as a kill mid-shard
        return real(*args, **kwargs)

    monkeypatch.setattr(shard_task, "build_sample", dies_on_third)
    with pytest.raises(KeyboardInterrupt):
        build_shards(root, ["00"], cfg, out, masks)
    assert _listing(out) == ["shard-00000.h5"]  # no manifest, no temp, no half shard
    assert json.loads((out / "run-report.json").read_text())["status"] == "interrupted"
    monkeypatch.setattr(shard_task, "build_sample", real)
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


def test_damaged_shard_after_a_cached_run_is_rebuilt(setup):
    root, masks, cfg, out = setup
    build_shards(root, ["00"], cfg, out, masks)
    build_shards(root, ["00"], cfg, out, masks)
    before = _hashes(out)  # every record is cached now; OUT is still checked (size and mtime)
    path = out / "shard-00002.h5"
    path.write_bytes(path.read_bytes()[:-100])
    s = build_shards(root, ["00"], cfg, out, masks)
    assert s.rebuilt == ("shard-00002.h5",) and _hashes(out) == before
    (out / "shard-00001.h5").unlink()
    s = build_shards(root, ["00"], cfg, out, masks)
    assert s.rebuilt == ("shard-00001.h5",) and _hashes(out) == before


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


def test_in_process_build_retries_and_collects_failures(setup, monkeypatch, tmp_path):
    """The one change of behaviour: --workers 0 retries a failing shard, and lists what still fails."""
    root, masks, cfg, out = setup
    real = shard_task.build_sample
    attempts = {"n": 0}

    def flaky_frame_3(reader, frame_id, *args, **kwargs):
        if frame_id == 3:
            attempts["n"] += 1
            if attempts["n"] == 1:
                raise RuntimeError("disk hiccup")  # the retry succeeds
        return real(reader, frame_id, *args, **kwargs)

    monkeypatch.setattr(shard_task, "build_sample", flaky_frame_3)
    s = build_shards(root, ["00"], cfg, out, masks)
    assert attempts["n"] == 2 and len(s.rebuilt) == 3

    def bad_frame_3(reader, frame_id, *args, **kwargs):
        if frame_id == 3:
            raise RuntimeError("unreadable sector")
        return real(reader, frame_id, *args, **kwargs)

    monkeypatch.setattr(shard_task, "build_sample", bad_frame_3)
    other = tmp_path / "other"
    with pytest.raises(ShardBuildError, match="1 of 3 shards failed") as err:
        build_shards(root, ["00"], cfg, other, masks)
    assert err.value.failures == [("shard-00001.h5", "RuntimeError: unreadable sector")]
    assert _listing(other) == ["shard-00000.h5", "shard-00002.h5"]  # the others are done; no manifest
    report = json.loads((other / "run-report.json").read_text())
    assert report["failures"][0]["attempts"] == 3 and "unreadable sector" in report["failures"][0]["traceback"]


def test_fail_fast_stops_at_the_first_failure(setup, monkeypatch):
    root, masks, cfg, out = setup

    def always(*args, **kwargs):
        raise RuntimeError("broken")

    monkeypatch.setattr(shard_task, "build_sample", always)
    plan = plan_build(root, ["00"], cfg, out, masks)
    with pytest.raises(ShardBuildError) as err:
        run_plan(plan, ClusterOptions(workers=0), fail_fast=True)
    assert err.value.failures[0] == ("shard-00000.h5", "RuntimeError: broken")
    assert [why for _, why in err.value.failures[1:]] == [
        "not run: the build stopped at the first failure (--fail-fast)"
    ] * 2


def test_force_rewrites_valid_shards(setup):
    root, masks, cfg, out = setup
    build_shards(root, ["00"], cfg, out, masks)
    before = _hashes(out)
    s = run_plan(plan_build(root, ["00"], cfg, out, masks), force=True)
    assert len(s.rebuilt) == 3 and _hashes(out) == before


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600)])
def test_shards_and_manifest_get_the_umask_mode(tmp_path, umask, mode):
    root = fake_dataset(tmp_path, range(4))
    old = os.umask(umask)
    try:
        build_shards(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "out", None)
    finally:
        os.umask(old)
    files = [*sorted((tmp_path / "out").glob("shard-*.h5")), tmp_path / "out" / "manifest.json"]
    assert len(files) == 2 and {f.stat().st_mode & 0o777 for f in files} == {mode}


def test_two_sequences_in_order(tmp_path):
    root = write_kitti(tmp_path / "ds", seq="07", frames=range(4))
    write_kitti(root, seq="03", frames=range(3), seed=5)
    s = build_shards(root, ["07", "03"], load_pipeline_config(None, TINY), tmp_path / "out", None)
    m = contract.load_manifest(tmp_path / "out")
    assert s.shards == 2 and [(x["sequence"], x["frame_id"]) for x in m["samples"]] == [("07", 1), ("07", 2), ("03", 1)]
