"""The build-masks stage declarations: neighbours rule, planning, spec wiring; the ignore mask end to end."""

import json

import numpy as np
import pytest
from helpers.fakes import write_kitti
from helpers.mask_cli import FRAMES, SEED, build
from helpers.mask_cli import SIZE as SMALL_SIZE

from datagen.config import load_pipeline_config
from datagen.masks import pipeline as mp
from datagen.out import mask_files, names
from datagen.readers import open_sequence
from datagen.readers.instances import read_instance_png
from datagen.synth import synthesize

SIZE = ["data.target_size=[32,64]"]


def reader_of(tmp_path, frames):
    root = write_kitti(tmp_path / "ds", frames=frames, size=(40, 100), n_poses=max(frames) + 1)
    return open_sequence(root, "00", load_pipeline_config(None, SIZE).data)


def test_plan_frames_skips_frames_without_temporal_frames(tmp_path):
    reader = reader_of(tmp_path, (0, 1, 2, 5, 9, 10))
    cfg = load_pipeline_config(None, SIZE)
    frames, skipped = mp.plan_frames([reader], cfg)
    assert frames == {"00": (0, 1, 2, 9, 10)}
    assert [(p.frame_id, p.stage) for p in skipped] == [(5, "neighbours")]
    assert "none of frames 4, 6 exists" in skipped[0].error
    # One neighbour is enough; --frames restricts what is processed, not what may be read.
    frames, _ = mp.plan_frames([reader], cfg, (1, 2))
    assert frames == {"00": (1, 2)}
    assert mp.frames_used(reader, (2,), cfg) == [1, 2]


def test_dilation_changes_neighbours(tmp_path):
    reader = reader_of(tmp_path, (0, 1, 2, 3, 4))
    cfg = load_pipeline_config(None, SIZE + ["data.dilation=2"])
    assert mp.neighbour_ids(reader, 2, cfg) == [0, 4]
    frames, skipped = mp.plan_frames([reader], cfg)
    assert frames == {"00": (0, 1, 2, 3, 4)} and not skipped


def test_read_views_needs_stereo_and_a_neighbour(tmp_path):
    reader = reader_of(tmp_path, (0, 1, 2))
    cfg = load_pipeline_config(None, SIZE)
    views = mp.read_views(reader, 1, cfg)
    assert views.frame_ids == (0, 2) and views.keyframe.shape == (32, 64, 3) and views.baseline == pytest.approx(0.5)
    mono = open_sequence(write_kitti(tmp_path / "mono", stereo=False), "00", cfg.data)
    with pytest.raises(ValueError, match="no stereo"):
        mp.read_views(mono, 1, cfg)


def test_specs_declare_only_the_inputs_the_config_needs():
    def inputs(overrides):
        specs = {s.name: s for s in mp.mask_specs(load_pipeline_config(None, overrides))}
        return {name: [(i.stage, i.offsets) for i in s.inputs] for name, s in specs.items()}

    paper = inputs([])
    assert paper["moving"] == [("depth", (0,))]
    # t itself is required; the neighbours are optional (sequence ends, failed neighbours)
    assert paper["links"] == [("instances", (0,)), ("moving", (0,)), ("instances", (1,))]
    assert paper["tracks"] == [("links", (-1, 0, 1))]
    assert paper["match"] == [("tracks", (0,)), ("links", (0,)), ("instances", (0,))]
    by_name = {s.name: s for s in mp.mask_specs(load_pipeline_config(None, []))}
    assert [i.optional for i in by_name["links"].inputs] == [False, False, True]
    assert [i.optional for i in by_name["tracks"].inputs] == [True]  # a chunk decides the frames it has
    assert [i.optional for i in by_name["match"].inputs] == [False, False, False]
    assert by_name["tracks"].scope == "chunk" and by_name["tracks"].chunk_frames == 16
    assert [s for s, _ in paper["export"]] == ["match", "instances", "depth", "moving"]
    improved = inputs(["moving.occlusion=static_depth", "moving.pooling=instance", "export.previews=false"])
    assert improved["moving"] == [("depth", (0,)), ("depth", (-1, 1)), ("instances", (0,))]
    assert improved["export"] == [("match", (0,))]
    specs = mp.mask_specs(load_pipeline_config(None, []))
    assert [s.name for s in specs] == list(mp.STAGES)
    assert specs[-1].scope == "sequence" and specs[-2].scope == "frame"  # index, export (one task per frame)
    assert [(i.stage, i.optional) for i in specs[-1].inputs] == [("export", True)]


def test_track_pooling_and_ignore_mask_inputs():
    def inputs(overrides):
        specs = {s.name: s for s in mp.mask_specs(load_pipeline_config(None, overrides))}
        return {name: [(i.stage, i.offsets) for i in s.inputs] for name, s in specs.items()}

    track = inputs(["match.track_frames=3", "export.previews=false", "export.ignore_mask=true"])
    assert track["tracks"] == [("links", (-3, -2, -1, 0, 1, 2, 3))]
    assert track["export"] == [("match", (0,)), ("instances", (0,))]
    cfg = load_pipeline_config(None, SIZE + ["match.track_frames=3"])
    assert mp.match_neighbours(cfg) == (-3, -2, -1, 1, 2, 3)


def test_frames_used_include_the_track(tmp_path):
    reader = reader_of(tmp_path, (0, 1, 2, 3, 4, 5, 6))
    cfg = load_pipeline_config(None, SIZE + ["match.track_frames=2"])
    assert mp.frames_used(reader, (1,), cfg) == [0, 1, 2, 3]


def test_ignore_mask_holds_the_undecided_instances(tmp_path):
    dataset = tmp_path / "synth"
    synthesize(dataset, frames=FRAMES, seed=SEED, size=SMALL_SIZE)
    out = tmp_path / "out"
    # A high evidence minimum leaves many instances undecided at this size.
    sets = ["export.ignore_mask=true", "export.previews=false", "moving.min_evidence_pixels=60"]
    assert build(dataset, out, *[a for s in sets for a in ("--set", s)]) == 0
    undecided_frames = 0
    for frame in range(FRAMES):
        ignore = np.load(names.ignore_path(out, "00", frame))
        mask = mask_files.read_mask(out, "00", frame)
        assert ignore.dtype == bool and ignore.shape == SMALL_SIZE and not (ignore & mask).any()
        doc = json.loads(names.aux_json_path(out, "00", frame).read_text())
        labels = read_instance_png(dataset / "sequences/00/instances" / f"{frame:06d}.png")
        undecided = [r["id"] for r in doc["instances"] if r["decision"] == "undecided"]
        assert np.array_equal(ignore, np.isin(labels, undecided) & ~mask)
        undecided_frames += bool(undecided)
    assert undecided_frames > 0
