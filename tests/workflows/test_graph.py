"""The task graph: dependencies, sequence ends, dilation, skips, caching, pruning, --force."""

from __future__ import annotations

import dataclasses
import hashlib

import pytest
from toy_data import toy_config
from toy_run import load_npz, save_npz, toy_specs

from workflows.cache import write_checksum
from workflows.graph import TaskId, build_graph, downstream_of, stage_order
from workflows.plan import RunPlan, SequencePlan
from workflows.stage import StageInput, StageSpec
from workflows.status import CACHED, PENDING, SKIPPED

CFG = toy_config()


def plan(frames=range(8), available=None, dilation=1, seq="00") -> RunPlan:
    frames = tuple(frames)
    return RunPlan((SequencePlan(seq, frames, tuple(available if available is not None else frames)),), dilation)


def fake_result(path) -> None:
    """An empty cache entry with its checksum file (what counts as cached)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"")
    write_checksum(path, hashlib.sha256(b"").hexdigest())


def deps_of(graph, stage, frame, seq="00"):
    return sorted((d.id.stage, d.id.frame) for d in graph.tasks[TaskId(stage, seq, frame)].deps)


def test_match_depends_on_neighbours_with_optional_ends(tmp_path):
    g = build_graph(toy_specs(), plan(), CFG, "/ds", tmp_path)
    assert deps_of(g, "match", 3) == [("instances", 3), ("moving", 2), ("moving", 3), ("moving", 4)]
    assert deps_of(g, "match", 0) == [("instances", 0), ("moving", 0), ("moving", 1)]
    assert deps_of(g, "match", 7) == [("instances", 7), ("moving", 6), ("moving", 7)]
    assert deps_of(g, "export", None) == [("match", f) for f in range(8)]
    assert g.counts() == {"instances": 8, "depth": 8, "moving": 8, "match": 8, "export": 1}
    assert all(t.state == PENDING for t in g)
    order = list(g.tasks)
    assert all(order.index(d.id) < order.index(t.id) for t in g for d in t.deps)


def test_offsets_scale_with_dilation(tmp_path):
    g = build_graph(toy_specs(), plan(dilation=2), CFG, "/ds", tmp_path)
    assert deps_of(g, "match", 4) == [("instances", 4), ("moving", 2), ("moving", 4), ("moving", 6)]
    assert deps_of(g, "match", 1) == [("instances", 1), ("moving", 1), ("moving", 3)]


def test_neighbours_outside_the_range_are_computed_but_not_exported(tmp_path):
    g = build_graph(toy_specs(), plan(frames=range(3, 6), available=range(8)), CFG, "/ds", tmp_path)
    assert deps_of(g, "match", 3) == [("instances", 3), ("moving", 2), ("moving", 3), ("moving", 4)]
    assert TaskId("moving", "00", 2) in g.tasks and TaskId("moving", "00", 6) in g.tasks
    assert TaskId("match", "00", 2) not in g.tasks
    assert deps_of(g, "export", None) == [("match", f) for f in (3, 4, 5)]


def _strict_specs():
    """A stage that requires both neighbours (no optional ends)."""
    specs = toy_specs()
    strict = StageSpec("pair", (StageInput("depth", (-1, 1)),), ("moving",), specs[2].compute, save_npz, load_npz)
    export = StageSpec(
        "collect", (StageInput("pair", optional=True),), (), specs[4].compute, save_npz, load_npz, scope="sequence"
    )
    return [specs[1], strict, export]


def test_required_missing_neighbour_skips_with_reason(tmp_path):
    g = build_graph(_strict_specs(), plan(frames=range(4)), CFG, "/ds", tmp_path)
    first = g.tasks[TaskId("pair", "00", 0)]
    assert first.state == SKIPPED and "frame -1" in first.reason
    assert g.tasks[TaskId("pair", "00", 1)].state == PENDING
    # the per-sequence stage has optional inputs: it goes on without the skipped frames
    assert deps_of(g, "collect", None) == [("pair", 1), ("pair", 2)]


def test_an_optional_input_skipped_at_planning_is_absent(tmp_path):
    """Known before the run and the same every run: like a sequence end, and cached as usual."""
    specs = _strict_specs()
    tolerant = StageSpec(
        "around", (StageInput("pair", (-1, 1), optional=True),), (), specs[1].compute, save_npz, load_npz
    )
    g = build_graph([*specs[:2], tolerant], plan(frames=range(4)), CFG, "/ds", tmp_path)
    assert g.tasks[TaskId("around", "00", 1)].state == PENDING
    assert deps_of(g, "around", 1) == [("pair", 2)]  # pair of 0 is skipped: not a dependency
    assert all(not d.required for d in g.tasks[TaskId("around", "00", 1)].deps)  # may fail at run time: partial


def test_source_files_enter_the_keys_of_frame_stages(tmp_path):
    specs = [
        s if s.name != "depth" else dataclasses.replace(s, source_files=lambda ctx, seq, f: []) for s in toy_specs()
    ]
    state = {f: "a" for f in range(8)}
    keys = lambda g: {t.id: t.key for t in g}  # noqa: E731
    before = keys(build_graph(specs, plan(), CFG, "/ds", tmp_path, sources=lambda spec, seq, f: state[f]))
    state[5] = "b"  # frame 5's depth reads a file that changed
    after = keys(build_graph(specs, plan(), CFG, "/ds", tmp_path, sources=lambda spec, seq, f: state[f]))
    changed = {(t.stage, t.frame) for t in before if before[t] != after[t]}
    # depth and moving of 5; match of 4-6 (moving of t-1, t, t+1); the export
    assert changed == {("depth", 5), ("moving", 5), ("match", 4), ("match", 5), ("match", 6), ("export", None)}


def test_cached_results_are_reused_and_only_needed_tasks_kept(tmp_path):
    specs = toy_specs()
    g = build_graph(specs, plan(), CFG, "/ds", tmp_path)
    for t in g:  # pretend match ran for every frame
        if t.id.stage == "match":
            fake_result(t.path)
    g2 = build_graph(specs, plan(), CFG, "/ds", tmp_path)
    assert g2.counts() == {"instances": 0, "depth": 0, "moving": 0, "match": 8, "export": 1}
    assert g2.counts(CACHED)["match"] == 8 and g2.counts(PENDING)["export"] == 1
    # a threshold of match changes match's keys (and export's), not the cached upstream
    g3 = build_graph(specs, plan(), toy_config(["match.moving_ratio_threshold=0.3"]), "/ds", tmp_path)
    assert g3.counts(PENDING) == {"instances": 8, "depth": 8, "moving": 8, "match": 8, "export": 1}


def test_force_recomputes_a_stage_and_everything_after_it(tmp_path):
    specs = toy_specs()
    assert downstream_of(specs, ["moving"]) == {"moving", "match", "export"}
    g = build_graph(specs, plan(), CFG, "/ds", tmp_path)
    for t in g:
        fake_result(t.path)
    cached = build_graph(specs, plan(), CFG, "/ds", tmp_path)
    assert sum(cached.counts(PENDING).values()) == 0 and len(cached) == 1  # only the cached export
    forced = build_graph(specs, plan(), CFG, "/ds", tmp_path, force=["moving"])
    assert forced.counts(PENDING) == {"instances": 0, "depth": 0, "moving": 8, "match": 8, "export": 1}
    assert forced.counts(CACHED) == {"instances": 8, "depth": 8, "moving": 0, "match": 0, "export": 0}
    with pytest.raises(ValueError, match="unknown stage 'movng'"):
        build_graph(specs, plan(), CFG, "/ds", tmp_path, force=["movng"])


def test_stage_declarations_are_checked():
    specs = toy_specs()
    order = stage_order(list(reversed(specs)))
    assert all(order.index(i.stage) < order.index(s.name) for s in specs for i in s.inputs)
    a = StageSpec("a", (StageInput("b"),), (), specs[0].compute, save_npz, load_npz)
    b = StageSpec("b", (StageInput("a"),), (), specs[0].compute, save_npz, load_npz)
    with pytest.raises(ValueError, match="cycle"):
        stage_order([a, b])
    with pytest.raises(ValueError, match="unknown stage"):
        stage_order([a])
    with pytest.raises(ValueError, match="two stages"):
        stage_order([specs[0], specs[0]])
    frame_after_seq = StageSpec("late", (StageInput("export"),), (), specs[0].compute, save_npz, load_npz)
    with pytest.raises(ValueError, match="per-sequence"):
        stage_order([*specs, frame_after_seq])
