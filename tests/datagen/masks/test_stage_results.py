"""Cache files of the build-masks stages: each result type round-trips, at exactly the path given."""

import dataclasses

import numpy as np

from datagen.masks import stage_results as sio
from datagen.stages.types import DepthMaps, FrameDecision, InstanceRecord, Instances, MatchResult, MovingEvidence


def _roundtrip(tmp_path, result, save, load, name):
    path = tmp_path / name
    save(result, path)
    assert path.is_file()  # exactly the path given (no suffix appended)
    return load(path)


def test_results_roundtrip(tmp_path):
    rng = np.random.default_rng(0)
    inst = Instances(
        rng.random((2, 4, 5)) > 0.5, ("car", "pedestrian"), np.array([1.0, 0.5], np.float32), np.array([1001, 2002])
    )
    back = _roundtrip(tmp_path, inst, sio.save_instances, sio.load_instances, "i.npz")
    assert (
        np.array_equal(back.masks, inst.masks) and back.classes == inst.classes and np.array_equal(back.ids, inst.ids)
    )
    empty = _roundtrip(tmp_path, Instances.empty(4, 5), sio.save_instances, sio.load_instances, "e.npz")
    assert empty.masks.shape == (0, 4, 5)
    f, b = rng.random((4, 5)).astype(np.float32), rng.random((4, 5)) > 0.5
    depth = _roundtrip(tmp_path, DepthMaps(f, b, f + 1, ~b), sio.save_depth, sio.load_depth, "d.npz")
    assert np.array_equal(depth.static, f + 1) and np.array_equal(depth.static_valid, ~b)
    ev = MovingEvidence(f, b, f, b, f, b, b, ~b)
    assert np.array_equal(_roundtrip(tmp_path, ev, sio.save_moving, sio.load_moving, "m.npz").evidence, ~b)
    rec = InstanceRecord(1001, "car", 1.0, 7, 6, 0.5, (1001, 0.8), None, 0.45, "moving", 3, 0.4, None)
    decision = FrameDecision(MatchResult(b, (rec,)), 3, None)
    back = _roundtrip(tmp_path, decision, sio.save_decision, sio.load_decision, "x.npz")
    assert back.previous == 3 and back.next is None and back.result.records == (rec,)
    assert np.array_equal(back.result.mask, b)
    counts = {"moving_frames": 1, "frames": 3}
    assert _roundtrip(tmp_path, counts, sio.save_json, sio.load_json, "export.json") == counts


def test_same_result_same_bytes(tmp_path):
    # In-process and dask runs give the same bytes (datagen.masks.pipeline): a saver must be deterministic.
    f = np.random.default_rng(1).random((4, 5)).astype(np.float32)
    depth = DepthMaps(f, f > 0.5, f, f < 0.5)
    sio.save_depth(depth, tmp_path / "a")
    sio.save_depth(depth, tmp_path / "b")
    assert (tmp_path / "a").read_bytes() == (tmp_path / "b").read_bytes()


def test_links_and_tracks_roundtrip(tmp_path):
    from datagen.stages.track_pooling import FrameLinks
    from datagen.stages.types import TrackMatch

    ints = np.array([5, 0], np.int64)
    links = FrameLinks(7, np.array([3, 9]), ("car", "car"), np.array([1, 0.5], np.float32), ints, ints, ints)
    for nxt in (None, np.array([[0.25, 0.0, 1 / 3], [0.0, 0.7, 0.0]])):
        given = dataclasses.replace(links, next_iou=nxt)
        back = _roundtrip(tmp_path, given, sio.save_links, sio.load_links, "l.npz")
        assert back.frame_id == 7 and back.classes == ("car", "car") and np.array_equal(back.ids, links.ids)
        assert (back.next_iou is None) if nxt is None else np.array_equal(back.next_iou, nxt)
    empty = FrameLinks(2, np.zeros(0, np.int64), (), np.zeros(0, np.float32), *(np.zeros(0, np.int64),) * 3)
    assert _roundtrip(tmp_path, empty, sio.save_links, sio.load_links, "e.npz").classes == ()
    track = (TrackMatch(5, 2, 0.5, None), TrackMatch(6, 4, 1 / 3, 0.25))
    rec = InstanceRecord(3, "car", 1.0, 7, 6, 0.5, (1001, 0.8), None, 0.45, "moving", 3, 0.4, None, track)
    chunk = {4: ((rec,), 3, 5), 7: ((), None, None)}
    back = _roundtrip(tmp_path, chunk, sio.save_tracks, sio.load_tracks, "t.txt")
    assert sorted(back) == [4, 7] and back[4] == chunk[4] and back[7] == chunk[7]
