"""base.files: atomic writes (hidden temporary, fsync, rename, cleanup, umask mode) and hashing."""

from __future__ import annotations

import ast
import hashlib
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from base.files import TEMP_FILE, atomic_path, remove_temp_files, sha256_file, temp_path_for, write_text_atomic


def test_temp_names_are_hidden_keep_the_suffix_and_match_cleanup():
    tmp = temp_path_for(Path("/w/00/depth/000001-abc.npz"))
    assert tmp.parent == Path("/w/00/depth") and tmp.name.startswith(".") and tmp.suffix == ".npz"
    assert TEMP_FILE.match(tmp.name)
    assert TEMP_FILE.match(".shard-00002.h5.999.deadbeef.tmp")  # the shard writer's names before one helper
    assert not TEMP_FILE.match("000001-abc.npz") and not TEMP_FILE.match(".lock")


def test_atomic_path_writes_through_numpy_and_cleans_up_on_error(tmp_path):
    final = tmp_path / "a" / "000001-k.npz"
    with atomic_path(final) as tmp:
        np.savez(tmp, x=np.arange(3))
    assert np.load(final)["x"].tolist() == [0, 1, 2]
    with pytest.raises(RuntimeError):
        with atomic_path(final) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("writer died")
    assert np.load(final)["x"].tolist() == [0, 1, 2]  # the old file is untouched
    assert sorted(p.name for p in final.parent.iterdir()) == [final.name]  # no temporary left
    with pytest.raises(FileNotFoundError, match="did not create"):
        with atomic_path(tmp_path / "b.npz"):
            pass


WRITE_FOREVER = """
import os, sys
from pathlib import Path
from base.files import write_bytes_atomic
payload = os.urandom(1 << 20)
while True:
    write_bytes_atomic(Path(sys.argv[1]), payload)
"""


def test_a_killed_writer_never_leaves_a_partial_final_file(tmp_path):
    final = tmp_path / "blob.bin"
    proc = subprocess.Popen([sys.executable, "-c", WRITE_FOREVER, str(final)])
    deadline = time.monotonic() + 60
    while not final.exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert final.stat().st_size == 1 << 20
    remove_temp_files(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["blob.bin"]


def test_remove_temp_files_only_removes_temporaries(tmp_path):
    (tmp_path / "00" / "depth").mkdir(parents=True)
    keep = tmp_path / "00" / "depth" / "000001-k.npz"
    keep.write_bytes(b"x")
    temp_path_for(keep).write_bytes(b"partial")
    (tmp_path / ".index_mask.json.abcd1234.tmp").write_bytes(b"{")
    assert remove_temp_files(tmp_path, tmp_path / "missing") == 2
    assert [p.name for p in (tmp_path / "00" / "depth").iterdir()] == [keep.name]


def test_text_atomic(tmp_path):
    write_text_atomic(tmp_path / "m.json", "{}\n")
    assert (tmp_path / "m.json").read_text() == "{}\n" and len(list(tmp_path.iterdir())) == 1


def test_files_get_the_mode_the_umask_gives(tmp_path):
    old = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "a.txt", "x")
        with atomic_path(tmp_path / "b.npy") as tmp:
            np.save(tmp, np.zeros(2))
    finally:
        os.umask(old)
    assert {stat.S_IMODE((tmp_path / n).stat().st_mode) for n in ("a.txt", "b.npy")} == {0o644}


def test_sha256_file(tmp_path):
    (tmp_path / "x").write_bytes(b"abc" * 1000)
    assert sha256_file(tmp_path / "x") == hashlib.sha256(b"abc" * 1000).hexdigest()


def test_a_write_error_without_a_file_name_names_the_final_file(tmp_path, monkeypatch):
    final = tmp_path / "summary.json"
    real_fsync = os.fsync

    def full_disk(fd):  # ENOSPC surfaces at fsync on many filesystems, with no file name
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(OSError) as err:
        write_text_atomic(final, "{}")
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert err.value.errno == 28 and err.value.filename == str(final) and str(final) in str(err.value)
    assert list(tmp_path.iterdir()) == []  # no temporary file, nothing under the final name


def test_a_users_tmp_files_are_not_the_projects(tmp_path):
    users = [".notes.tmp", ".my.backup.tmp", ".a.tmp.npy", ".decade.tmp"]
    assert not [name for name in users if TEMP_FILE.match(name)]
    (tmp_path / "sub").mkdir()
    deep = temp_path_for(tmp_path / "sub" / "x.npy")
    top = temp_path_for(tmp_path / "y.json")
    for path in [deep, top] + [tmp_path / name for name in users]:
        path.write_bytes(b"x")
    assert remove_temp_files(tmp_path, recursive=False) == 1  # the top folder's own only
    assert deep.exists() and not top.exists() and all((tmp_path / name).exists() for name in users)


# ------------------------------------------------------------------ strict JSON

PRODUCT = ("base", "monorec", "workflows", "datagen")
# json.dumps that only feed a hash (never written as JSON): NaN there is no reader's problem.
HASHING = {"config_hash", "markdown_reference", "files_fingerprint", "task_key", "shard_key"}


def test_write_json_atomic_refuses_nan(tmp_path):
    from base import write_json_atomic

    path = tmp_path / "f.json"
    with pytest.raises(ValueError) as err:
        write_json_atomic(path, {"abs_rel": float("nan")})
    assert str(err.value) == (
        f"{path}: refusing to write NaN or infinity as JSON (Out of range float values are not JSON compliant: nan)"
    )
    assert not path.exists() and list(tmp_path.iterdir()) == []
    write_json_atomic(path, {"a": [1, 2.5]}, indent=1)
    assert path.read_text() == '{\n "a": [\n  1,\n  2.5\n ]\n}\n'


def _json_calls(tree: ast.AST):
    """(enclosing function name, call) of every json.dump / json.dumps call."""
    for func in [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]:
        for call in ast.walk(func):
            if (
                isinstance(call, ast.Call)
                and isinstance(call.func, ast.Attribute)
                and call.func.attr in ("dump", "dumps")
                and isinstance(call.func.value, ast.Name)
                and call.func.value.id == "json"
            ):
                yield func.name, call


def test_every_json_the_product_writes_is_strict():
    repo = Path(__file__).resolve().parents[2]
    loose = []
    for pkg in PRODUCT:
        for path in sorted((repo / pkg).rglob("*.py")):
            for name, call in _json_calls(ast.parse(path.read_text())):
                strict = any(k.arg == "allow_nan" and getattr(k.value, "value", None) is False for k in call.keywords)
                if not strict and name not in HASHING:
                    loose.append(f"{path.relative_to(repo)}:{call.lineno} ({name})")
    assert loose == []
