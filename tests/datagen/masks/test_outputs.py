"""Output layout v1: official-loader conventions, atomic writes, determinism, readers."""

import json
import os
from dataclasses import replace

import numpy as np
import pytest
import torch

from datagen.masks import outputs as mio
from datagen.stages.types import InstanceRecord, MatchResult, TrackMatch

H, W = 8, 12


def result(moving=True) -> MatchResult:
    mask = np.zeros((H, W), bool)
    if moving:
        mask[2:5, 3:7] = True
    records = (
        InstanceRecord(1001, "car", 1.0, 12, 10, 0.8, (1001, 0.91234567), None, 0.75, "moving", 8, 0.7, None),
        InstanceRecord(1002, "car", 1.0, 30, 3, None, None, (1005, 0.5), None, "undecided"),
        InstanceRecord(2001, "pedestrian", 0.5, 9, 9, 0.1, None, None, 0.1, "static", 1),
    )
    return MatchResult(mask=mask, records=records if moving else ())


def test_paths(tmp_path):
    assert mio.mask_path(tmp_path, "07", 168) == tmp_path / "sequences/07/mvobj_mask/000168.npy"
    assert mio.index_mask_path(tmp_path, "07") == tmp_path / "sequences/07/index_mask.json"
    assert mio.aux_json_path(tmp_path, "07", 5) == tmp_path / "sequences/07/aux/000005.json"
    assert mio.preview_path(tmp_path, "07", 5) == tmp_path / "sequences/07/aux/000005.png"
    assert mio.summary_path(tmp_path) == tmp_path / "summary.json"
    with pytest.raises(ValueError):
        mio.mask_path(tmp_path, "../x", 1)
    with pytest.raises(ValueError):
        mio.mask_path(tmp_path, "07", -1)


def test_mask_as_the_official_loader_reads_it(tmp_path):
    r = result()
    path = mio.write_mask(tmp_path, "07", 168, r.mask, target_hw=(H, W))
    # The official KittiOdometryDataset: np.load, float32 tensor, unsqueeze(0).
    loaded = torch.tensor(np.load(path), dtype=torch.float32).unsqueeze(0)
    assert loaded.shape == (1, H, W) and loaded.sum() == 12
    back = mio.read_mask(tmp_path, "07", 168)
    assert back.dtype == bool and np.array_equal(back, r.mask)
    assert mio.list_masks(tmp_path, "07") == {168: path}


def test_mask_bytes_are_deterministic(tmp_path):
    mask = result().mask
    a = mio.write_mask(tmp_path / "a", "00", 1, mask).read_bytes()
    b = mio.write_mask(tmp_path / "b", "00", 1, mask.astype(np.uint8)).read_bytes()  # 0/1 accepted
    assert a == b
    np.save(tmp_path / "ref.npy", mask)
    assert a == (tmp_path / "ref.npy").read_bytes()


def test_mask_checks(tmp_path):
    with pytest.raises(ValueError, match="target size"):
        mio.write_mask(tmp_path, "00", 1, np.zeros((H, W), bool), target_hw=(H, W + 1))
    with pytest.raises(ValueError, match="bool or 0/1"):
        mio.write_mask(tmp_path, "00", 1, np.full((H, W), 2, np.uint8))
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        mio.write_mask(tmp_path, "00", 1, np.zeros((1, H, W), bool))
    with pytest.raises(FileNotFoundError, match="000009.npy: mask not found"):
        mio.read_mask(tmp_path, "00", 9)


def test_index_mask_keys_and_order(tmp_path):
    path = mio.write_index_mask(tmp_path, "07", {10: True, 9: False, 168: True, 0: False})
    text = path.read_text()
    assert list(json.loads(text)) == ["0", "9", "10", "168"]  # frame order, no zero padding
    assert mio.read_index_mask(tmp_path, "07") == {0: False, 9: False, 10: True, 168: True}
    # The official loader keeps frame k when str(k) is a key with value true.
    m = json.loads(text)
    kept = [k for k in range(200) if str(k) in m and m[str(k)]]
    assert kept == [10, 168]


def test_index_from_masks(tmp_path):
    mio.write_mask(tmp_path, "00", 3, result(True).mask)
    mio.write_mask(tmp_path, "00", 12, result(False).mask)
    assert mio.index_mask_from_masks(tmp_path, "00") == {3: True, 12: False}


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "sequences/00/mvobj_mask/000001.npy"

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        mio.write_mask(tmp_path, "00", 1, result().mask)
    assert not target.exists()
    assert list(target.parent.iterdir()) == []
    monkeypatch.undo()
    mio.write_mask(tmp_path, "00", 1, result().mask)
    assert [p.name for p in target.parent.iterdir()] == ["000001.npy"]


def test_aux_document(tmp_path):
    r = result()
    path = mio.write_aux(tmp_path, "07", 168, r, 167, None, extra={"backends": {"instances": "files"}})
    doc = mio.read_aux(tmp_path, "07", 168)
    assert doc["schema_version"] == 1 and doc["layout_version"] == 1
    assert (doc["sequence"], doc["frame_id"], doc["neighbours"]) == ("07", 168, {"prev": 167, "next": None})
    assert doc["counts"] == {"instances": 3, "moving": 1, "static": 1, "undecided": 1}
    assert doc["has_moving_object"] is True and doc["mask_pixels"] == 12
    first = doc["instances"][0]
    assert first["class"] == "car" and first["match_prev"] == {"id": 1001, "iou": 0.912346, "moving_ratio": 0.7}
    assert first["match_next"] is None and first["decision"] == "moving"
    assert doc["instances"][1]["moving_ratio"] is None and doc["instances"][1]["decision"] == "undecided"
    assert doc["backends"] == {"instances": "files"}
    # Byte-deterministic and a faithful round trip (up to the float rounding).
    again = mio.write_aux(tmp_path / "b", "07", 168, r, 167, None, extra={"backends": {"instances": "files"}})
    assert path.read_bytes() == again.read_bytes()
    back = mio.records_from_aux(doc)
    assert [b.decision for b in back] == [x.decision for x in r.records]
    assert back[0].match_prev == (1001, 0.912346) and back[1].match_next == (1005, 0.5)
    with pytest.raises(ValueError, match="clashes"):
        mio.aux_document("07", 1, r, None, None, extra={"frame_id": 3})


def test_aux_track_only_with_track_pooling():
    r = result()
    plain = mio.aux_document("07", 168, r, 167, 169)
    assert all("track" not in rec for rec in plain["instances"])  # match.track_frames 1: today's documents
    track = (TrackMatch(166, 1001, 0.8, 1.0), TrackMatch(170, 1001, 0.7, None))
    records = (replace(r.records[0], track=track), replace(r.records[1], track=()), r.records[2])
    doc = mio.aux_document("07", 168, MatchResult(r.mask, records), 167, 169)
    assert doc["instances"][0]["track"] == [
        {"frame": 166, "id": 1001, "iou": 0.8, "moving_ratio": 1.0},
        {"frame": 170, "id": 1001, "iou": 0.7, "moving_ratio": None},
    ]
    assert doc["instances"][1]["track"] == [] and "track" not in doc["instances"][2]
    back = mio.records_from_aux(json.loads(mio.canonical_json(doc)))
    assert back[0].track == track and back[1].track == () and back[2].track is None


def test_ignore_mask_beside_the_mask(tmp_path):
    assert mio.ignore_path(tmp_path, "07", 168) == tmp_path / "sequences/07/mvobj_ignore/000168.npy"
    ignore = np.zeros((H, W), bool)
    ignore[5:7, 0:4] = True
    path = mio.write_ignore(tmp_path, "07", 168, ignore, (H, W))
    loaded = np.load(path)
    assert loaded.dtype == bool and np.array_equal(loaded, ignore)
    assert np.array_equal(mio.read_ignore(tmp_path, "07", 168), ignore)
    assert path.read_bytes() == mio.write_ignore(tmp_path / "b", "07", 168, ignore).read_bytes()
    with pytest.raises(ValueError, match="target size"):
        mio.write_ignore(tmp_path, "07", 1, ignore, (H + 1, W))
    # The mask folder (what the official loader lists) holds masks only.
    mio.write_mask(tmp_path, "07", 168, result().mask)
    assert list(mio.list_masks(tmp_path, "07")) == [168]


def test_canonical_json():
    assert mio.canonical_json({"b": 1.23456789, "a": -0.0, "c": np.float32(0.5), "d": np.int64(3)}) == (
        '{\n "a": 0.0,\n "b": 1.234568,\n "c": 0.5,\n "d": 3\n}\n'
    )
    with pytest.raises(ValueError, match="non-finite"):
        mio.canonical_json({"x": float("nan")})


def test_preview_round_trip(tmp_path):
    img = np.random.default_rng(0).integers(0, 256, (10, 14, 3), dtype=np.uint8)
    path = mio.write_preview(tmp_path, "00", 2, img)
    assert np.array_equal(mio.read_preview(tmp_path, "00", 2), img)
    assert mio.write_preview(tmp_path / "b", "00", 2, img).read_bytes() == path.read_bytes()
    with pytest.raises(ValueError, match="uint8"):
        mio.write_preview(tmp_path, "00", 2, img.astype(np.float32))
