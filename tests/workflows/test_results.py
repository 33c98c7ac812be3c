"""StageResults: one stage's results for chosen frames, from a run's cache (verified) or computed into it."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from toy_data import toy_config, toy_context
from toy_run import Behaviour, load_npz, save_npz, toy_specs
from wf_support import SEQ, TOY_FRAMES, run_toy

from workflows import RunPlan, SequencePlan, StageInput, StageResults, StageSpec, TaskFailed, WorkDirBusy
from workflows.cache import is_cached, read_manifest, verify_entry, work_dir_lock

NEVER = Behaviour(fail_frames=TOY_FRAMES)  # a stage that must not be computed raises if it is


def results(dataset, out, stage="moving", frames=TOY_FRAMES, behaviours=None, specs=None, **kw) -> StageResults:
    plan = RunPlan((SequencePlan(SEQ, tuple(frames), TOY_FRAMES),))
    context = toy_context(dataset, (SEQ,), toy_config(), out)
    return StageResults(specs or toy_specs(behaviours), stage, plan, context, **kw)


def entry(work, stage, frame):
    (path,) = (work / SEQ / stage).glob(f"{frame:06d}-*.npz")
    return path


def test_cached_results_are_loaded_from_the_files_the_run_wrote(reference, tmp_path):
    dataset, _ = reference
    out = tmp_path / "out"
    run_toy(dataset, out)
    moving = results(dataset, out, behaviours={"depth": NEVER, "moving": NEVER})
    assert moving.work_dir == out / ".work" and moving.missing == 0
    manifest = {t["frame"]: t["path"] for t in read_manifest(out / ".work")["tasks"] if t["stage"] == "moving"}
    assert {f: moving.path(SEQ, f).relative_to(moving.work_dir).as_posix() for f in TOY_FRAMES} == manifest
    with moving.session():  # nothing to compute: the work directory stays free
        with work_dir_lock(out / ".work"):
            got = moving.get(SEQ, 3)
    np.testing.assert_array_equal(got["moving"], load_npz(moving.path(SEQ, 3))["moving"])
    assert (moving.loaded, moving.computed) == (1, 0)
    with pytest.raises(KeyError):
        moving.path(SEQ, 99)


def test_a_missing_result_is_computed_with_what_it_needs_and_cached_where_a_run_finds_it(reference, tmp_path):
    dataset, _ = reference
    out = tmp_path / "out"
    moving = results(dataset, out, frames=(2, 3))  # an empty cache: depth and moving to compute
    assert moving.missing == 2
    with moving.session():
        with pytest.raises(WorkDirBusy):  # held while results are computed into it
            with work_dir_lock(out / ".work"):
                pass
        first = moving.get(SEQ, 2)
    assert (moving.loaded, moving.computed, moving.missing) == (0, 1, 1)
    verify_entry(moving.path(SEQ, 2))  # saved with its checksum
    assert is_cached(entry(out / ".work", "depth", 2)) and not list((out / ".work" / SEQ / "depth").glob("000003-*"))
    # A run of the whole pipeline takes both as cached: the keys are the run's.
    report, _ = run_toy(dataset, out)
    computed = {(o.id.stage, o.id.frame) for o in report.outcomes if o.computed}
    assert ("moving", 2) not in computed and ("depth", 2) not in computed and ("moving", 3) in computed
    np.testing.assert_array_equal(first["moving"], load_npz(moving.path(SEQ, 2))["moving"])


def test_computing_outside_a_session_takes_the_lock(reference, tmp_path):
    dataset, _ = reference
    out = tmp_path / "out"
    moving = results(dataset, out, frames=(4,))
    with work_dir_lock(out / ".work"):  # a run is using the cache
        with pytest.raises(WorkDirBusy, match="in use by another running command"):
            moving.get(SEQ, 4)
    assert moving.get(SEQ, 4)["moving"].shape and moving.computed == 1


def test_corrupt_results_and_inputs_are_recomputed(reference, tmp_path):
    dataset, _ = reference
    out, work = tmp_path / "out", tmp_path / "out" / ".work"
    run_toy(dataset, out)
    want = {f: load_npz(entry(work, "moving", f))["moving"] for f in (2, 5)}
    moving_2 = entry(work, "moving", 2)
    moving_2.write_bytes(moving_2.read_bytes()[:100])  # truncated: found while planning
    depth_5 = entry(work, "depth", 5)
    data = bytearray(depth_5.read_bytes())
    data[len(data) // 2] ^= 0x01  # a bit flipped in an input: found when moving of 5 reads it
    depth_5.write_bytes(bytes(data))
    entry(work, "moving", 5).unlink()
    moving = results(dataset, out, frames=(2, 5), behaviours={"depth": Behaviour(fail_frames=(2,))})
    assert moving.missing == 2 and not moving_2.exists()  # the corrupt entry is gone
    with moving.session():
        got = {f: moving.get(SEQ, f)["moving"] for f in (2, 5)}
    assert moving.computed == 2
    for f in (2, 5):
        np.testing.assert_array_equal(got[f], want[f])
        verify_entry(moving.path(SEQ, f))
    verify_entry(entry(work, "depth", 5))  # recomputed, not the flipped bytes


def test_a_failure_is_a_clear_error(reference, tmp_path):
    dataset, _ = reference
    out = tmp_path / "out"
    moving = results(dataset, out, frames=(1, 2), behaviours={"depth": Behaviour(fail_frames=(1,))})
    with pytest.raises(TaskFailed, match="depth of sequence 00, frame 1: RuntimeError: toy failure of depth") as err:
        moving.get(SEQ, 1)
    assert err.value.why.startswith("RuntimeError: toy failure") and err.value.label == "depth of sequence 00, frame 1"
    with pytest.raises(TaskFailed):  # asked again: the same failure, not a retry
        moving.get(SEQ, 1)
    assert moving.get(SEQ, 2)["moving"].any() and (moving.computed, moving.missing) == (1, 1)
    assert not [p for p in (out / ".work").rglob("*") if "000001" in p.name]  # nothing saved for the failed frame


def test_a_frame_skipped_for_a_missing_input_and_bad_requests(reference, tmp_path):
    dataset, _ = reference
    out = tmp_path / "out"
    pair = StageSpec("pair", (StageInput("depth", (1,)),), (), functools.partial(_pair), save_npz, load_npz)
    specs = [*toy_specs(), pair]
    last = results(dataset, out, stage="pair", frames=(6, 7), specs=specs)
    assert last.missing == 1  # frame 7 has no frame 8: skipped while planning, not missing
    assert last.get(SEQ, 6)["d"].shape
    with pytest.raises(TaskFailed, match="pair of sequence 00, frame 7: needs depth of frame 8"):
        last.get(SEQ, 7)
    with pytest.raises(ValueError, match="per sequence"):
        results(dataset, out, stage="export")
    with pytest.raises(ValueError, match="unknown stage"):
        results(dataset, out, stage="nothing")


def _pair(ctx, sequence, frame, inputs):
    return {"d": inputs[("depth", frame + 1)]["static"]}
