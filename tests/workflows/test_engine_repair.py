"""run_stages with damaged caches and the command hooks: corrupt entries recomputed once, stale outputs rerun."""

from __future__ import annotations

import json

from toy_data import toy_config, toy_context
from toy_run import toy_specs
from wf_support import SEQ, TOY_FRAMES, output_files, run_toy

from workflows import ClusterOptions, RunHooks, RunOptions, RunPlan, run_stages
from workflows.cache import is_cached, read_manifest, verify_entry


def _entry(work, stage, frame):
    (path,) = (work / SEQ / stage).glob(f"{frame:06d}-*.npz")
    return path


def test_a_truncated_and_a_bit_flipped_entry_are_recomputed_once(reference, tmp_path):
    dataset, expected = reference
    out = tmp_path / "out"
    work = out / ".work"
    run_toy(dataset, out)
    depth = _entry(work, "depth", 2)
    depth.write_bytes(depth.read_bytes()[:100])  # truncated
    moving = _entry(work, "moving", 5)
    data = bytearray(moving.read_bytes())
    data[len(data) // 2] ^= 0x01  # one bit flipped, same size
    moving.write_bytes(bytes(data))
    # a change of match's config makes match read every moving result (cached): moving of 5 is flipped
    report, text = run_toy(dataset, out, overrides=["match.moving_ratio_threshold=0.3"])
    assert report.status == "ok" and report.exit_code == 0
    assert {(r["stage"], r["frame"]) for r in report.repaired} == {("moving", 5)}
    assert "corrupt cache entr" in text and "moving of sequence 00, frame 5" in text
    verify_entry(moving)  # rewritten with a matching checksum
    assert not [p for p in work.rglob(".*") if p.name != ".lock"]  # the first round's partial results are gone
    doc = json.loads((out / "run-report.json").read_text())
    assert "checksum mismatch" in doc["repaired"][0]["reason"] and doc["failures"] == []
    fresh, _ = run_toy(dataset, tmp_path / "fresh", overrides=["match.moving_ratio_threshold=0.3"])
    assert output_files(out) == output_files(tmp_path / "fresh")
    # a change of moving's config makes moving read depth: depth of 2 is truncated
    report, text = run_toy(dataset, out, overrides=["moving.depth_ratio_threshold=1.2"])
    assert report.status == "ok"
    assert {(r["stage"], r["frame"]) for r in report.repaired} == {("depth", 2)}
    verify_entry(depth)
    run_toy(dataset, tmp_path / "fresh2", overrides=["moving.depth_ratio_threshold=1.2"])
    assert output_files(out) == output_files(tmp_path / "fresh2")
    del expected


def test_a_corrupt_entry_read_while_planning_is_recomputed(reference, tmp_path):
    dataset, expected = reference
    out = tmp_path / "out"
    run_toy(dataset, out)
    (export,) = (out / ".work" / SEQ / "export").glob("sequence-*.json")
    export.write_text("{}")
    cfg = toy_config()
    plan = RunPlan.from_frame_ids({SEQ: TOY_FRAMES})
    seen = []

    def check(task_id, load):
        seen.append(task_id.stage)  # asked for every cached task
        if task_id.stage == "export":
            load()  # the check reads the result: a corrupt one is deleted and recomputed
        return None

    report = run_stages(
        toy_specs(),
        plan,
        toy_context(dataset, (SEQ,), cfg, out),
        ClusterOptions(workers=0),
        options=RunOptions(progress=False),
        stream=open("/dev/null", "w"),
        hooks=RunHooks(check_cached=check),
    )
    assert set(seen) == {"instances", "depth", "moving", "match", "export"} and report.status == "ok"
    assert [(r["stage"], r["reason"][:17]) for r in report.repaired] == [("export", "checksum mismatch")]
    assert is_cached(export) and output_files(out) == expected


def test_hooks_rerun_stale_tasks_prepare_and_finish(reference, tmp_path):
    dataset, expected = reference
    out = tmp_path / "out"
    run_toy(dataset, out)
    (out / f"sequences/{SEQ}/index_mask.json").unlink()  # what the cached export wrote is gone
    calls = []

    def check(task_id, load):
        gone = not (out / f"sequences/{SEQ}/index_mask.json").is_file()
        return "index_mask.json is missing" if task_id.stage == "export" and gone else None

    def prepare(to_compute):
        calls.append(("prepare", sorted(tid.stage for tid in to_compute)))

    def finish(report):
        calls.append(("finish", report.status, [p for p in (out / ".work").rglob(".*.partial*")]))

    plan = RunPlan.from_frame_ids({SEQ: TOY_FRAMES})
    report = run_stages(
        toy_specs(),
        plan,
        toy_context(dataset, (SEQ,), toy_config(), out),
        ClusterOptions(workers=0),
        options=RunOptions(progress=False),
        stream=open("/dev/null", "w"),
        hooks=RunHooks(check, prepare, finish),
    )
    assert calls == [("prepare", ["export"]), ("finish", "ok", [])]
    assert [(r["stage"], r["reason"]) for r in report.rerun] == [("export", "index_mask.json is missing")]
    assert {t["stage"]: t["status"] for t in read_manifest(out / ".work")["tasks"]}["export"] == "computed"
    assert output_files(out) == expected
