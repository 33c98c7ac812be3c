"""Per-chunk stages: a task per run of planned frames, the inputs of each of its frames, consumers per frame."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from toy_data import toy_config

from workflows.chunks import chunks
from workflows.graph import TaskId, build_graph, stage_order
from workflows.graph_runners import run_in_process
from workflows.plan import RunPlan, SequencePlan
from workflows.stage import StageInput, StageSpec
from workflows.status import COMPUTED, SKIPPED

CFG = toy_config()


def _save(result, path) -> None:
    path.write_text(json.dumps(result))


def _load(path):
    return json.loads(path.read_text())


def _frame_value(ctx, seq, frame, inputs):
    return frame * 10


def _chunk_sum(ctx, seq, frames, inputs):
    # frames: the chunk's frames; inputs: the "a" results of each frame and its next neighbour
    return {"frames": list(frames), "seen": sorted(f for _, f in inputs), "sum": sum(inputs[k] for k in inputs)}


def _from_chunk(ctx, seq, frame, inputs):
    (chunk,) = [inputs[k] for k in inputs if k[0] == "c"]
    return {"frame": frame, "chunk": chunk["frames"], "sum": chunk["sum"]}


def specs(required=False):
    return [
        StageSpec("a", (), (), _frame_value, _save, _load, suffix=".json"),
        StageSpec(
            "c",
            (StageInput("a", (0, 1), optional=not required),),
            (),
            _chunk_sum,
            _save,
            _load,
            ".json",
            "chunk",
            chunk_frames=2,
        ),
        StageSpec("b", (StageInput("c"),), (), _from_chunk, _save, _load, suffix=".json"),
    ]


def plan(frames, available) -> RunPlan:
    return RunPlan((SequencePlan("00", tuple(frames), tuple(available)),), 1)


def test_chunks_cut_the_planned_frames():
    assert chunks((3, 4, 5, 6, 7), 2) == [(3, 4), (5, 6), (7,)]
    assert chunks((), 4) == []


def test_a_chunk_task_takes_each_frames_inputs_once_and_consumers_find_their_chunk(tmp_path):
    g = build_graph(specs(), plan(range(1, 6), range(8)), CFG, "/ds", tmp_path)
    chunk_tasks = {t.id.frame: t.frames for t in g if t.id.stage == "c"}
    assert chunk_tasks == {1: (1, 2), 3: (3, 4), 5: (5,)}
    assert [d.id for d in g.tasks[TaskId("c", "00", 1)].deps] == [TaskId("a", "00", f) for f in (1, 2, 3)]
    assert [d.id for d in g.tasks[TaskId("b", "00", 4)].deps] == [TaskId("c", "00", 3)]
    assert TaskId("a", "00", 6) in g.tasks  # the neighbour of the last chunk, outside the range
    order = list(g.tasks)
    assert all(order.index(d.id) < order.index(t.id) for t in g for d in t.deps)


def test_chunk_tasks_run_with_their_frames(tmp_path):
    specs_by_name = {s.name: s for s in specs()}
    g = build_graph(specs(), plan(range(0, 5), range(5)), CFG, "/ds", tmp_path)
    outcomes = run_in_process(g, None, specs_by_name, 0, False, lambda o: None)
    assert all(o.status == COMPUTED for o in outcomes.values())
    b3 = _load(Path(outcomes[TaskId("b", "00", 3)].path))
    assert b3 == {"frame": 3, "chunk": [2, 3], "sum": 20 + 30 + 40}
    last = _load(Path(outcomes[TaskId("c", "00", 4)].path))
    assert last == {"frames": [4], "seen": [4], "sum": 40}  # frame 5 is past the sequence end: absent


def test_a_required_input_missing_for_one_frame_skips_the_chunk(tmp_path):
    g = build_graph(specs(required=True), plan(range(0, 5), range(5)), CFG, "/ds", tmp_path)
    assert g.tasks[TaskId("c", "00", 4)].state == SKIPPED
    assert g.tasks[TaskId("b", "00", 4)].state == SKIPPED
    assert g.tasks[TaskId("c", "00", 2)].state != SKIPPED


def test_scope_rules():
    with pytest.raises(ValueError, match="chunk_frames"):
        StageSpec("c", (), (), _chunk_sum, _save, _load, scope="chunk")
    with pytest.raises(ValueError, match="chunk_frames"):
        StageSpec("c", (), (), _chunk_sum, _save, _load, chunk_frames=3)
    seq_on_chunk = StageSpec("s", (StageInput("c"),), (), _chunk_sum, _save, _load, scope="sequence")
    with pytest.raises(ValueError, match="cannot consume per-chunk"):
        stage_order([*specs(), seq_on_chunk])


def _fails_at_zero(ctx, seq, frame, inputs):
    if frame == 0:
        raise RuntimeError("frame 0 is broken")
    return frame * 10


def test_a_chunk_is_partial_only_for_the_frames_whose_inputs_failed(tmp_path):
    broken = [dataclasses.replace(specs()[0], compute=_fails_at_zero), *specs()[1:]]
    g = build_graph(broken, plan(range(0, 4), range(4)), CFG, "/ds", tmp_path)
    outcomes = run_in_process(g, None, {s.name: s for s in broken}, 0, False, lambda o: None)
    chunk = outcomes[TaskId("c", "00", 0)]
    assert chunk.partial and chunk.partial_frames == (0,)  # frame 1 reads a of 1 and 2, both fine
    assert outcomes[TaskId("b", "00", 0)].partial
    assert not outcomes[TaskId("b", "00", 1)].partial and outcomes[TaskId("b", "00", 1)].status == COMPUTED
    assert not outcomes[TaskId("c", "00", 2)].partial
