"""Run plans: units named by an identity text (a plan whose units are not frames)."""

from __future__ import annotations

import io

import pytest
from toy_data import toy_config, toy_context
from toy_run import toy_specs
from wf_support import SEQ, TOY_FRAMES, make_dataset

from workflows import ClusterOptions, RunOptions, RunPlan, SequencePlan, run_stages
from workflows.graph import TaskId, build_graph

CFG = toy_config()


def _plan(identities: dict) -> RunPlan:
    return RunPlan((SequencePlan(SEQ, TOY_FRAMES, TOY_FRAMES, identities),))


def test_unit_identities_enter_the_keys_of_their_units_only(tmp_path):
    plain = build_graph(toy_specs(), RunPlan.from_frame_ids({SEQ: TOY_FRAMES}), CFG, "/ds", tmp_path)
    same = build_graph(toy_specs(), _plan({}), CFG, "/ds", tmp_path)
    assert {t.id: t.key for t in plain} == {t.id: t.key for t in same}  # no identity: the usual keys
    a = build_graph(toy_specs(), _plan({3: "samples 6, 7"}), CFG, "/ds", tmp_path)
    b = build_graph(toy_specs(), _plan({3: "samples 6, 7, 8"}), CFG, "/ds", tmp_path)
    changed = {(t.id.stage, t.id.frame) for t in a if t.key != b.tasks[t.id].key}
    # Every stage of unit 3 and what consumes it (match of 2 and 4 read moving of 3; the export reads all).
    assert changed == {
        ("instances", 3),
        ("depth", 3),
        ("moving", 3),
        ("match", 2),
        ("match", 3),
        ("match", 4),
        ("export", None),
    }
    assert a.tasks[TaskId("depth", SEQ, 3)].key != plain.tasks[TaskId("depth", SEQ, 3)].key


def test_identities_of_unknown_units_are_refused():
    with pytest.raises(ValueError, match=r"identities of frames \[9\]"):
        SequencePlan(SEQ, (0, 1), (0, 1), {9: "x"})


def test_a_changed_identity_recomputes_that_unit_only(tmp_path):
    context = toy_context(make_dataset(tmp_path / "ds"), (SEQ,), CFG, tmp_path / "out")

    def run(version_of_5: int):
        identities = {f: f"unit {f} v{version_of_5 if f == 5 else 1}" for f in TOY_FRAMES}
        return run_stages(
            toy_specs(), _plan(identities), context, ClusterOptions(workers=0), RunOptions(), stream=io.StringIO()
        )

    first = run(1)
    assert first.status == "ok" and first.stages["depth"].computed == len(TOY_FRAMES)
    assert sum(s.computed for s in run(1).stages.values()) == 0
    computed = sorted((o.id.stage, o.id.frame or -1) for o in run(2).outcomes if o.status == "computed")
    assert [f for s, f in computed if s == "depth"] == [5]
    assert [f for s, f in computed if s == "match"] == [4, 5, 6]
    assert ("export", -1) in computed
