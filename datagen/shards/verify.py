"""``datagen verify``: check a shard folder against its manifest.

Per shard: the file exists, its SHA-256 matches the manifest, it opens, its
schema and shapes match. Per sample: the arrays hash to the manifest's
checksum and the ids match. The whole-file hash catches a flipped byte
anywhere (also in HDF5 metadata); the per-sample checks say which samples a
damaged shard still serves correctly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Union

import h5py
import numpy as np

from base import sha256_file
from monorec import sample_checksum
from monorec import shard_format as contract


@dataclass(frozen=True)
class BadShard:
    """A shard file that failed verification, and why."""

    file: str
    reason: str


@dataclass(frozen=True)
class BadSample:
    """A sample that failed verification: where it is (file, index, sequence, frame) and why."""

    file: str
    index: int
    sequence: str
    frame_id: int
    reason: str


@dataclass
class VerifyReport:
    """Result of :func:`verify_shards`; ``ok`` when nothing is bad."""

    folder: Path
    shards: int = 0
    samples: int = 0
    bad_shards: list[BadShard] = field(default_factory=list)
    bad_samples: list[BadSample] = field(default_factory=list)
    unlisted: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether no shard and no sample is bad."""
        return not self.bad_shards and not self.bad_samples


def verify_shards(folder: Union[str, Path], progress: Optional[Callable[[int, int], None]] = None) -> VerifyReport:
    """Verify every shard and sample listed in ``folder/manifest.json``.

    Raises:
        FileNotFoundError: no manifest.
        monorec.data.ShardError: the manifest is unreadable or from a newer schema.
    """
    folder = Path(folder)
    manifest = contract.load_manifest(folder)
    datasets = manifest["layout"]["datasets"]
    by_shard: dict[str, list[dict]] = {}
    for rec in manifest["samples"]:
        by_shard.setdefault(rec["shard"], []).append(rec)
    report = VerifyReport(folder, shards=len(manifest["shards"]), samples=len(manifest["samples"]))
    listed = {s["file"] for s in manifest["shards"]}
    report.unlisted = sorted(p.name for p in folder.glob(contract.SHARD_GLOB) if p.name not in listed)
    sequences = [s["name"] for s in manifest["sequences"]]
    for done, shard in enumerate(manifest["shards"], start=1):
        _verify_shard(folder / shard["file"], shard, by_shard.get(shard["file"], []), datasets, sequences, report)
        if progress:
            progress(done, report.shards)
    return report


def _verify_shard(
    path: Path, shard: dict, records: list[dict], datasets: dict, sequences: list[str], report: VerifyReport
) -> None:
    name = path.name
    if not path.is_file():
        report.bad_shards.append(BadShard(name, "missing"))
        report.bad_samples.extend(
            BadSample(name, r["index"], r["sequence"], r["frame_id"], "shard missing") for r in records
        )
        return
    digest = sha256_file(path)
    if digest != shard["sha256"]:
        report.bad_shards.append(
            BadShard(name, f"SHA-256 {digest[:16]}... differs from the manifest's {shard['sha256'][:16]}...")
        )
    if len(records) != int(shard["samples"]):
        report.bad_shards.append(
            BadShard(name, f"manifest lists {len(records)} samples, shard entry says {shard['samples']}")
        )
    try:
        with h5py.File(path, "r") as h:
            contract.check_shard_file(h, path, int(shard["samples"]), datasets)
            names = [n for n in datasets if n != contract.SAMPLE_SHA256]
            for rec in records:
                reason = _verify_sample(h, names, rec, sequences)
                if reason:
                    report.bad_samples.append(BadSample(name, rec["index"], rec["sequence"], rec["frame_id"], reason))
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        # h5py raises OSError for damaged metadata or chunks; ShardError is a ValueError.
        report.bad_shards.append(BadShard(name, f"unreadable: {exc}"))
        done = {(b.file, b.index) for b in report.bad_samples}
        report.bad_samples.extend(
            BadSample(name, r["index"], r["sequence"], r["frame_id"], "shard unreadable")
            for r in records
            if (name, r["index"]) not in done
        )


def _verify_sample(h: h5py.File, names: list[str], rec: dict, sequences: list[str]) -> str:
    """Why the sample is bad, or '' when it is fine."""
    i = int(rec["index"])
    try:
        arrays = {n: np.asarray(h[n][i]) for n in names}
    except (OSError, ValueError) as exc:
        if "filter" in str(exc):  # fletcher32 (schema 2) or a compressed chunk that does not inflate
            return f"unreadable: a chunk fails its checksum or decompression (damaged bytes): {exc}"
        return f"unreadable: {exc}"
    if sample_checksum(arrays) != rec["sha256"]:
        return "checksum differs from the manifest"
    stored = h[contract.SAMPLE_SHA256][i].decode()
    if stored != rec["sha256"]:
        return "checksum differs from the one stored in the shard"
    seq = int(arrays[contract.SEQUENCE_INDEX])
    if seq >= len(sequences) or sequences[seq] != rec["sequence"] or int(arrays[contract.FRAME_ID]) != rec["frame_id"]:
        return "sequence or frame id differs from the manifest"
    return ""
