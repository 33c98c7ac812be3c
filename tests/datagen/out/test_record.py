"""OUT/record.json: entries per task, what a rerun checks, and the files an export declares."""

import json
from pathlib import Path

import pytest

from datagen.out.names import record_path
from datagen.out.record import (
    PARTIAL,
    REWRITING,
    OutputRecord,
    RecordCheck,
    file_entry,
    write_files,
)

OWNER = ("export", "00", 3)


def _written(tmp_path):
    out = tmp_path / "out"
    files = {out / "sequences/00/mvobj_mask/000003.npy": b"mask", out / "sequences/00/aux/000003.json": b"{}\n"}
    entries = write_files(out, files)
    record = OutputRecord(out)
    record.put(OWNER, entries, "cfgA")
    record.save()
    return out, entries


def test_write_files_returns_entries_and_the_record_round_trips(tmp_path):
    out, entries = _written(tmp_path)
    assert entries == {
        "sequences/00/mvobj_mask/000003.npy": file_entry(b"mask"),
        "sequences/00/aux/000003.json": file_entry(b"{}\n"),
    }
    doc = json.loads(record_path(out).read_text())
    assert doc["schema_version"] == 1 and doc["files"]["sequences/00/aux/000003.json"]["frame"] == 3
    again = OutputRecord.load(out)
    assert again.problem == "" and sorted(again.owned(*OWNER)) == sorted(entries)
    # a task that no longer writes a file: put says which, drop forgets everything
    assert again.put(
        OWNER, {"sequences/00/mvobj_mask/000003.npy": entries["sequences/00/mvobj_mask/000003.npy"]}, "c"
    ) == ["sequences/00/aux/000003.json"]
    assert again.drop(OWNER) == ["sequences/00/mvobj_mask/000003.npy"] and again.files == {}


def test_check_says_why_a_cached_output_is_stale(tmp_path):
    out, entries = _written(tmp_path)
    record = OutputRecord.load(out)
    check = RecordCheck(record, "cfgA", ["export"])
    assert check.why_stale(OWNER, entries) is None
    assert "another config" in RecordCheck(record, "cfgB", ["export"]).why_stale(OWNER, entries)
    assert check.why_stale(("export", "00", 4), entries) == "not in OUT's record"
    other = dict(entries, **{"sequences/00/aux/000003.json": file_entry(b"[]\n")})
    assert "another version" in check.why_stale(OWNER, other)
    mask = out / "sequences/00/mvobj_mask/000003.npy"
    mask.write_bytes(b"ma")  # truncated
    assert "is 2 bytes, the record says 4" in check.why_stale(OWNER, entries)
    mask.write_bytes(b"MASK")  # same size, other bytes: only --verify sees it
    assert check.why_stale(OWNER, entries) is None
    assert "differs from the record" in RecordCheck(record, "cfgA", ["export"], verify=True).why_stale(OWNER, entries)
    mask.unlink()
    assert "is missing" in check.why_stale(OWNER, entries)
    record.mark_rewriting([OWNER])
    assert REWRITING in check.why_stale(OWNER, entries)
    record.put(OWNER, entries, "cfgA", PARTIAL)
    assert PARTIAL in check.why_stale(OWNER, entries)


@pytest.mark.parametrize("text", ["{", '{"schema_version": 99}', '{"schema_version": 1, "files": {"a": 1}}'])
def test_an_unusable_record_makes_every_output_stale(tmp_path, text):
    out, entries = _written(tmp_path)
    record_path(out).write_text(text)
    record = OutputRecord.load(out)
    assert record.problem and record.files == {}
    assert "unusable" in RecordCheck(record, "cfgA", ["export"]).why_stale(OWNER, entries)


def test_a_failed_write_leaves_none_of_the_task_files(tmp_path, monkeypatch):
    import errno

    out = tmp_path / "out"
    real = Path.write_bytes

    def full_disk(path, data):  # the temporary file of the JSON: the disk is full, the error names no file
        if path.suffix == ".json":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, data)

    monkeypatch.setattr(Path, "write_bytes", full_disk)
    files = {out / "m/000001.npy": b"mask", out / "a/000001.json": b"{}"}
    with pytest.raises(OSError, match="No space left") as err:
        write_files(out, files)
    assert err.value.errno == errno.ENOSPC and err.value.filename == str(out / "a/000001.json")
    assert not (out / "m/000001.npy").exists()
