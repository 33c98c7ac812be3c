"""Cache keys, layout, atomic writes, temp-file cleanup and the work-dir lock."""

from __future__ import annotations

import os

import pytest
from toy_data import toy_config

from workflows.cache import result_path, stage_digest, task_key, work_dir_lock
from workflows.errors import WorkDirBusy


def test_digest_depends_only_on_listed_sections():
    base = toy_config()
    moved = toy_config(["moving.depth_ratio_threshold=1.7"])
    assert stage_digest(base, ("moving",)) != stage_digest(moved, ("moving",))
    assert stage_digest(base, ("data", "instances")) == stage_digest(moved, ("data", "instances"))
    # dotted paths narrow a stage to a sub-section
    model = toy_config(["instances.model.score_threshold=0.3"])
    assert stage_digest(base, ("instances.threshold",)) == stage_digest(model, ("instances.threshold",))
    assert stage_digest(base, ("instances.model",)) != stage_digest(model, ("instances.model",))
    with pytest.raises(ValueError, match="no section 'movng'"):
        stage_digest(base, ("movng",))


def test_keys_chain_through_inputs():
    a = task_key("match", "1", "d", "/ds", [("moving", 4, "k1"), ("moving", 5, "k2")])
    assert a == task_key("match", "1", "d", "/ds", [("moving", 5, "k2"), ("moving", 4, "k1")])  # order-free
    assert a != task_key("match", "1", "d", "/ds", [("moving", 4, "k1"), ("moving", 5, "k3")])  # upstream change
    assert a != task_key("match", "1", "d", "/ds", [("moving", 5, "k2")])  # an input absent
    assert a != task_key("match", "2", "d", "/ds", [("moving", 4, "k1"), ("moving", 5, "k2")])  # stage version
    assert a != task_key("match", "1", "d", "/other", [("moving", 4, "k1"), ("moving", 5, "k2")])  # dataset


def test_layout(tmp_path):
    assert result_path(tmp_path, "07", "depth", 12, "abc", ".npz") == tmp_path / "07" / "depth" / "000012-abc.npz"
    assert (
        result_path(tmp_path, "07", "export", None, "abc", ".json") == tmp_path / "07" / "export" / "sequence-abc.json"
    )
    with pytest.raises(ValueError):
        result_path(tmp_path, "../x", "depth", 1, "abc", ".npz")


def test_work_dir_lock_excludes_a_second_run(tmp_path):
    with work_dir_lock(tmp_path / "w"):
        with pytest.raises(WorkDirBusy):
            with work_dir_lock(tmp_path / "w"):
                pass
    with work_dir_lock(tmp_path / "w"):  # released
        pass


def test_files_fingerprint_follows_size_and_mtime(tmp_path):
    from workflows.fingerprint import files_fingerprint

    a, b = tmp_path / "a.png", tmp_path / "b.png"
    a.write_bytes(b"1234")
    b.write_bytes(b"xy")
    first = files_fingerprint([a, b])
    assert files_fingerprint([b, a, a]) == first  # order and duplicates do not matter
    stat = a.stat()
    os.utime(a, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1))  # rewritten in place, same size
    assert files_fingerprint([a, b]) != first
    missing = files_fingerprint([a, tmp_path / "gone.png"])
    assert missing == files_fingerprint([a, tmp_path / "gone.png"]) != files_fingerprint([a])


def test_checksums_mark_what_is_cached_and_catch_damage(tmp_path):
    import hashlib

    from workflows.cache import CorruptCacheEntry, checksum_path, is_cached, load_verified, verify_entry, write_checksum

    entry = tmp_path / "000001-abc.npz"
    entry.write_bytes(b"result bytes")
    assert not is_cached(entry)  # no checksum file: not a cached result
    write_checksum(entry, hashlib.sha256(b"result bytes").hexdigest())
    assert is_cached(entry) and checksum_path(entry).name == "000001-abc.npz.sha256"
    assert load_verified(entry, lambda p: p.read_bytes()) == b"result bytes"
    entry.write_bytes(b"result byte")  # truncated
    with pytest.raises(CorruptCacheEntry, match="checksum mismatch") as err:
        verify_entry(entry)
    assert err.value.path == entry
    checksum_path(entry).write_text("not a digest\n")
    with pytest.raises(CorruptCacheEntry, match="no valid checksum"):
        verify_entry(entry)


def test_a_busy_lock_names_its_holder(tmp_path):
    with work_dir_lock(tmp_path / "w") as path:
        assert f"pid {os.getpid()}" in path.read_text()
        with pytest.raises(WorkDirBusy, match=f"pid {os.getpid()} on .*{path}"):
            with work_dir_lock(tmp_path / "w"):
                pass
