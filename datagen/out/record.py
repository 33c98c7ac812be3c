"""``OUT/record.json``: what the exports wrote into OUT, so that a rerun checks OUT instead of trusting it.

Schema :data:`RECORD_SCHEMA_VERSION` (docs/mask-layout.md)::

    {
     "schema_version": 1,
     "layout_version": 1,
     "config_hash": "<config hash of the last run>",
     "files": {
      "sequences/00/mvobj_mask/000003.npy": {
       "size": 131200, "sha256": "<hex>", "config_hash": "<hex>",
       "sequence": "00", "frame": 3, "stage": "export", "state": "written"
      },
      "sequences/00/index_mask.json": {..., "frame": null, "stage": "index"},
      "summary.json": {..., "sequence": null, "frame": null, "stage": "summary"}
     }
    }

Every file an output task writes is one entry, keyed by its path relative to
OUT, and owned by that task (``stage``, ``sequence``, ``frame``). The record
is generic over files: a task declares what it wrote (:func:`write_files`
returns the entries its result carries), so another per-frame file (e.g. an
ignore mask) or another command's file (a report) is one more entry.

``state`` is ``written`` (complete), ``partial`` (computed without a failed
input: rewritten by the next run) or ``rewriting`` (a run was rewriting it
when the record was last saved: a run that died keeps it so, and the next
run rewrites it).

How a rerun uses it (:class:`RecordCheck`, the ``check_cached`` hook of
:func:`workflows.run_stages`): an output task found in the cache is current
only when the record lists exactly the files its cached result lists, with
the same size and SHA-256, this run's config hash and state ``written``, and
each file in OUT has the recorded size (with ``--verify``: the recorded
SHA-256 too). Anything else runs the task again, which rewrites its files.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional

from base import sha256_file, write_bytes_atomic
from datagen.out.json_text import canonical_json, read_json
from datagen.out.names import LAYOUT_VERSION, PathLike, record_path

RECORD_SCHEMA_VERSION = 1
WRITTEN, PARTIAL, REWRITING = "written", "partial", "rewriting"
Owner = tuple[str, Optional[str], Optional[int]]  # (stage, sequence, frame)


def relative_name(out: PathLike, path: PathLike) -> str:
    """``path`` relative to OUT, with ``/`` separators (the record's keys)."""
    return Path(path).relative_to(Path(out)).as_posix()


def file_entry(data: bytes) -> dict:
    """``{"size", "sha256"}`` of bytes about to be written."""
    return {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def write_files(out: PathLike, files: Mapping[Path, bytes]) -> dict[str, dict]:
    """Write each file atomically (mode from the umask); return ``name -> {"size", "sha256"}``.

    Args:
        out: the output folder (names in the result are relative to it).
        files: absolute path under ``out`` -> its bytes.

    Raises:
        OSError: a write failed (e.g. a full disk); the message names the file.
            The files this call wrote before it are deleted and the one that
            failed leaves nothing (no temporary file either), so a task's
            files are in OUT all together or not at all (old versions of
            them may have been replaced or removed).
    """
    entries = {}
    written: list[Path] = []
    try:
        for path, data in files.items():
            write_bytes_atomic(path, data)
            written.append(Path(path))
            entries[relative_name(out, path)] = file_entry(data)
    except OSError:
        for path in written:  # all of a task's files or none: the run redoes the task
            path.unlink(missing_ok=True)
        raise
    return entries


class OutputRecord:
    """The record of one output folder, in memory.

    Attributes:
        out: the output folder.
        files: name -> entry (see the module docstring).
        config_hash: the config hash of the run that saved it last.
        problem: why an existing record could not be used ("" when fine);
            an unusable record counts as empty, so every output is rewritten.
    """

    def __init__(self, out: PathLike, files: Optional[dict] = None, config_hash: str = "", problem: str = ""):
        self.out = Path(out)
        self.files: dict[str, dict] = dict(files or {})
        self.config_hash = config_hash
        self.problem = problem
        self._owned: dict[Owner, list[str]] = {}
        for name, e in self.files.items():
            self._owned.setdefault((e["stage"], e["sequence"], e["frame"]), []).append(name)

    @staticmethod
    def load(out: PathLike) -> "OutputRecord":
        """The record in ``out``; empty when there is none or it is unusable (``problem`` says why)."""
        path = record_path(out)
        if not path.is_file():
            return OutputRecord(out)
        try:
            doc = read_json(path, "output record")
        except (OSError, ValueError) as exc:
            return OutputRecord(out, problem=str(exc))
        if not isinstance(doc, dict) or doc.get("schema_version") != RECORD_SCHEMA_VERSION:
            return OutputRecord(out, problem=f"{path}: not an output record of schema version {RECORD_SCHEMA_VERSION}")
        files = doc.get("files")
        if not isinstance(files, dict) or not all(_valid_entry(e) for e in files.values()):
            return OutputRecord(out, problem=f"{path}: malformed file entries")
        return OutputRecord(out, files, str(doc.get("config_hash", "")))

    def save(self) -> Path:
        """Write ``OUT/record.json`` atomically."""
        doc = {
            "schema_version": RECORD_SCHEMA_VERSION,
            "layout_version": LAYOUT_VERSION,
            "config_hash": self.config_hash,
            "files": self.files,
        }
        return write_bytes_atomic(record_path(self.out), canonical_json(doc).encode())

    def owned(self, stage: str, sequence: Optional[str], frame: Optional[int]) -> list[str]:
        """Names of the files the task ``(stage, sequence, frame)`` wrote, per the record."""
        return list(self._owned.get((stage, sequence, frame), ()))

    def put(self, owner: Owner, entries: Mapping[str, dict], config_hash: str, state: str = WRITTEN) -> list[str]:
        """Replace what ``owner`` wrote by ``entries``; return the names it owned before and no longer does."""
        old = self._owned.pop(owner, [])
        for name in old:
            del self.files[name]
        stage, sequence, frame = owner
        for name, e in entries.items():
            previous = self.files.get(name)
            if previous is not None:  # a name another task owned: it is this one's now
                self._owned[(previous["stage"], previous["sequence"], previous["frame"])].remove(name)
            self.files[name] = {
                "size": int(e["size"]),
                "sha256": str(e["sha256"]),
                "config_hash": config_hash,
                "stage": stage,
                "sequence": sequence,
                "frame": frame,
                "state": state,
            }
        if entries:
            self._owned[owner] = list(entries)
        return [name for name in old if name not in entries]

    def put_written(self, owner: Owner, paths: Iterable[PathLike], config_hash: str) -> None:
        """Record files already in OUT (written by another step, e.g. ``report.html``) as ``owner``'s.

        Paths outside OUT (a point cloud written elsewhere) are not recorded.
        """
        entries = {}
        for path in paths:
            path = Path(path)
            if path.is_file() and path.resolve().is_relative_to(self.out.resolve()):
                name = path.resolve().relative_to(self.out.resolve()).as_posix()
                entries[name] = {"size": path.stat().st_size, "sha256": sha256_file(path)}
        self.put(owner, entries, config_hash)

    def drop(self, owner: Owner) -> list[str]:
        """Forget what ``owner`` wrote; return those names."""
        return self.put(owner, {}, self.config_hash)

    def mark_rewriting(self, owners: Iterable[Owner]) -> None:
        """Mark the files of tasks about to run as being rewritten."""
        for owner in owners:
            for name in self.owned(*owner):
                self.files[name]["state"] = REWRITING

    def remove_files(self, names: Iterable[str]) -> None:
        """Delete files from OUT (outputs no longer produced, or of failed tasks)."""
        for name in names:
            (self.out / name).unlink(missing_ok=True)


def record_written(out: PathLike, stage: str, paths: Iterable[PathLike]) -> Path:
    """Add files a command wrote into OUT (``pointcloud.json``, ``report.html``, ...) to OUT's record.

    The files are owned by ``(stage, None, None)``; what that owner recorded
    before is replaced. Call it while holding OUT's lock.
    """
    record = OutputRecord.load(out)
    record.put_written((stage, None, None), paths, record.config_hash)
    return record.save()


def _valid_entry(e: Any) -> bool:
    keys = {"size", "sha256", "config_hash", "stage", "sequence", "frame", "state"}
    return isinstance(e, dict) and keys <= set(e) and isinstance(e["size"], int) and isinstance(e["sha256"], str)


class RecordCheck:
    """The ``check_cached`` hook: is a cached output task's result what OUT holds?

    Args:
        record: OUT's record as the run found it.
        config_hash: this run's config hash.
        stages: the output stages (others are always current).
        verify: also compare every file's SHA-256 (``--verify``), not only its size.
        files_of: ``files_of(result) -> {name: {"size", "sha256"}}``, the files a cached result lists.
    """

    def __init__(
        self,
        record: OutputRecord,
        config_hash: str,
        stages: Iterable[str],
        verify: bool = False,
        files_of: Callable[[Any], Mapping[str, dict]] = lambda result: result["files"],
    ):
        self.record = record
        self.config_hash = config_hash
        self.stages = frozenset(stages)
        self.verify = verify
        self.files_of = files_of
        self.checked = 0
        self.current: dict[Owner, Any] = {}  # cached results found current: what OUT holds for them

    def __call__(self, task_id: Any, load: Callable[[], Any]) -> Optional[str]:
        """None when the cached result of an output task is what OUT holds, else why not."""
        if task_id.stage not in self.stages:
            return None
        self.checked += 1
        owner = (task_id.stage, task_id.sequence, task_id.frame)
        result = load()
        try:
            files = dict(self.files_of(result))
        except (KeyError, TypeError, ValueError, AttributeError):
            return "its cached result lists no files"
        why = self.why_stale(owner, files)
        if why is None:
            self.current[owner] = result
        return why

    def why_stale(self, owner: Owner, files: Mapping[str, dict]) -> Optional[str]:
        """Why OUT does not hold ``files`` for ``owner`` (None: it does)."""
        if self.record.problem:
            return f"OUT's record is unusable ({self.record.problem})"
        owned = set(self.record.owned(*owner))
        if not owned and files:
            return "not in OUT's record"
        if owned != set(files):
            return "OUT's record lists other files for it"
        for name, want in files.items():
            rec = self.record.files[name]
            if rec["state"] != WRITTEN:
                return f"{name} is {rec['state']} in OUT's record"
            if rec["config_hash"] != self.config_hash:
                return f"{name} was written with another config (hash {rec['config_hash']})"
            if rec["size"] != want["size"] or rec["sha256"] != want["sha256"]:
                return f"{name} in OUT is another version"
            path = self.record.out / name
            try:
                size = os.stat(path).st_size
            except FileNotFoundError:
                return f"{name} is missing"
            if size != rec["size"]:
                return f"{name} is {size} bytes, the record says {rec['size']}"
            if self.verify and sha256_file(path) != rec["sha256"]:
                return f"{name} differs from the record (SHA-256)"
        return None
