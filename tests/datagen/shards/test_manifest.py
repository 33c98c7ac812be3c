"""datagen.shards.manifest: content and the schema check of monorec.data.load_manifest."""

from __future__ import annotations

import json

import pytest

from base.config import to_plain
from datagen.config import load_pipeline_config
from datagen.shards.layout import ShardLayout
from datagen.shards.manifest import SampleRecord, ShardRecord, build_manifest, write_manifest
from monorec import data as contract

LAYOUT = ShardLayout((8, 16), (-1, 1), 1, stereo=False, masks=False, sparse_depth=False, gt_depth=False)


def _manifest(tmp_path, samples):
    return build_manifest(
        config=to_plain(load_pipeline_config(None)),
        dataset=tmp_path,
        layout_name="kitti",
        sequences=[{"name": "00"}],
        masks=None,
        layout=LAYOUT,
        shards=[ShardRecord("shard-00000.h5", len(samples), "ab" * 32, 10, "k")],
        samples=samples,
    )


def _sample(i, gt=False):
    return SampleRecord("shard-00000.h5", i, "00", i + 1, False, 0, 128, False, gt, "cd" * 32)


def test_content(tmp_path):
    m = _manifest(tmp_path, [_sample(0), _sample(1)])
    assert m["schema_version"] == contract.SHARD_SCHEMA_VERSION
    assert m["config"]["shards"]["samples_per_shard"] == 256 and m["source"]["masks"] is None
    assert m["source"]["stereo"] is False and m["layout"]["views"] == ["keyframe", "frame-1", "frame+1"]
    assert m["samples"][1] == {
        "shard": "shard-00000.h5",
        "index": 1,
        "sequence": "00",
        "frame_id": 2,
        "moving": False,
        "moving_pixels": 0,
        "image_pixels": 128,
        "has_sparse_depth": False,
        "has_gt_depth": False,
        "sha256": "cd" * 32,
    }
    assert "all zeros" in m["targets"]["note"]
    assert "all zeros" in _manifest(tmp_path, [_sample(0, gt=True)])["targets"]["note"]


def test_written_atomically_and_loadable(tmp_path):
    path = write_manifest(tmp_path, _manifest(tmp_path, [_sample(0)]))
    assert [p.name for p in tmp_path.iterdir()] == ["manifest.json"]
    assert contract.load_manifest(tmp_path)["shards"][0]["sha256"] == "ab" * 32
    assert contract.load_manifest(path)["samples"][0]["frame_id"] == 1


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda m: m.update(schema_version=contract.SHARD_SCHEMA_VERSION + 1), "newer"),
        (lambda m: m.pop("schema_version"), "schema_version"),
        (lambda m: m.pop("samples"), "'samples'"),
        (lambda m: m["layout"].pop("views"), "'views'"),
    ],
)
def test_bad_manifests_are_refused_naming_the_file(tmp_path, edit, message):
    m = _manifest(tmp_path, [_sample(0)])
    edit(m)
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(contract.ShardError, match=message) as err:
        contract.load_manifest(tmp_path)
    assert "manifest.json" in str(err.value)


def test_not_json(tmp_path):
    (tmp_path / "manifest.json").write_text("{")
    with pytest.raises(contract.ShardError, match="not valid JSON"):
        contract.load_manifest(tmp_path)
