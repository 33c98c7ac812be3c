"""OUT's per-frame records (datagen/out/aux_files.py): the aux document, its round trip, previews."""

import json
from dataclasses import replace

import numpy as np
import pytest
from helpers.out_results import result

from datagen.out import aux_files, json_text
from datagen.stages.types import MatchResult, TrackMatch


def test_aux_document(tmp_path):
    r = result()
    path = aux_files.write_aux(tmp_path, "07", 168, r, 167, None, extra={"backends": {"instances": "files"}})
    doc = aux_files.read_aux(tmp_path, "07", 168)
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
    again = aux_files.write_aux(tmp_path / "b", "07", 168, r, 167, None, extra={"backends": {"instances": "files"}})
    assert path.read_bytes() == again.read_bytes()
    back = aux_files.records_from_aux(doc)
    assert [b.decision for b in back] == [x.decision for x in r.records]
    assert back[0].match_prev == (1001, 0.912346) and back[1].match_next == (1005, 0.5)
    with pytest.raises(ValueError, match="clashes"):
        aux_files.aux_document("07", 1, r, None, None, extra={"frame_id": 3})


def test_aux_track_only_with_track_pooling():
    r = result()
    plain = aux_files.aux_document("07", 168, r, 167, 169)
    assert all("track" not in rec for rec in plain["instances"])  # match.track_frames 1: today's documents
    track = (TrackMatch(166, 1001, 0.8, 1.0), TrackMatch(170, 1001, 0.7, None))
    records = (replace(r.records[0], track=track), replace(r.records[1], track=()), r.records[2])
    doc = aux_files.aux_document("07", 168, MatchResult(r.mask, records), 167, 169)
    assert doc["instances"][0]["track"] == [
        {"frame": 166, "id": 1001, "iou": 0.8, "moving_ratio": 1.0},
        {"frame": 170, "id": 1001, "iou": 0.7, "moving_ratio": None},
    ]
    assert doc["instances"][1]["track"] == [] and "track" not in doc["instances"][2]
    back = aux_files.records_from_aux(json.loads(json_text.canonical_json(doc)))
    assert back[0].track == track and back[1].track == () and back[2].track is None


def test_preview_round_trip(tmp_path):
    img = np.random.default_rng(0).integers(0, 256, (10, 14, 3), dtype=np.uint8)
    path = aux_files.write_preview(tmp_path, "00", 2, img)
    assert np.array_equal(aux_files.read_preview(tmp_path, "00", 2), img)
    assert aux_files.write_preview(tmp_path / "b", "00", 2, img).read_bytes() == path.read_bytes()
    with pytest.raises(ValueError, match="uint8"):
        aux_files.write_preview(tmp_path, "00", 2, img.astype(np.float32))
