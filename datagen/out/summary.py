"""The run summary of ``build-masks``: counters, failures and skips, written as ``OUT/summary.json``.

Where the file lives is :func:`datagen.out.names.summary_path`; this module
says what it holds (schema :data:`SUMMARY_SCHEMA_VERSION`) and writes it with
OUT's atomic, byte-deterministic JSON (:func:`datagen.out.json_text.canonical_json`,
:func:`base.files.write_bytes_atomic`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from base import write_bytes_atomic
from datagen.out.json_text import canonical_json, read_json
from datagen.out.names import LAYOUT_VERSION, PathLike, summary_path
from datagen.stages.types import MatchResult

SUMMARY_SCHEMA_VERSION = 1


@dataclass(frozen=True)
class FrameProblem:
    """A frame that failed (a stage raised) or was skipped (e.g. no neighbour).

    Attributes:
        sequence, frame_id: the frame.
        stage: the stage that raised, or ``"neighbours"`` etc. for a skip.
        error: the message.
    """

    sequence: str
    frame_id: int
    stage: str
    error: str


@dataclass
class RunSummary:
    """Counters of one run, written as ``OUT/summary.json``.

    Attributes:
        frames: frames whose mask was written.
        instances: instances seen in those frames.
        accepted, static, undecided: instances by decision.
        failures: frames where a stage raised.
        skipped: frames not processed, with the reason.
        stage_seconds: stage name -> total seconds spent in it.
        info: free-form run information (config hash, backends, device, ...).
    """

    frames: int = 0
    instances: int = 0
    accepted: int = 0
    static: int = 0
    undecided: int = 0
    failures: list[FrameProblem] = field(default_factory=list)
    skipped: list[FrameProblem] = field(default_factory=list)
    stage_seconds: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def add_frame(self, result: MatchResult) -> None:
        """Count a frame's match result."""
        self.frames += 1
        for r in result.records:
            self.instances += 1
            self.accepted += r.decision == "moving"
            self.static += r.decision == "static"
            self.undecided += r.decision == "undecided"

    def add_counts(self, counts: dict) -> None:
        """Count a frame from its export result's ``counts`` (instances, moving, static, undecided)."""
        self.frames += 1
        self.instances += int(counts["instances"])
        self.accepted += int(counts["moving"])
        self.static += int(counts["static"])
        self.undecided += int(counts["undecided"])

    def add_seconds(self, stage: str, seconds: float) -> None:
        """Add time spent in a stage."""
        self.stage_seconds[stage] = self.stage_seconds.get(stage, 0.0) + float(seconds)

    def as_dict(self) -> dict:
        """Plain data for JSON, with seconds per frame per stage."""
        per_frame = {k: v / self.frames for k, v in self.stage_seconds.items()} if self.frames else {}

        def problems(items):
            return [{"sequence": p.sequence, "frame_id": p.frame_id, "stage": p.stage, "error": p.error} for p in items]

        return {
            "schema_version": SUMMARY_SCHEMA_VERSION,
            "layout_version": LAYOUT_VERSION,
            "frames": self.frames,
            "instances": self.instances,
            "accepted": self.accepted,
            "static": self.static,
            "undecided": self.undecided,
            "failures": problems(self.failures),
            "skipped": problems(self.skipped),
            "stage_seconds": dict(self.stage_seconds),
            "stage_seconds_per_frame": per_frame,
            "info": dict(self.info),
        }


def write_summary(out: PathLike, summary: RunSummary) -> Path:
    """Write ``OUT/summary.json``."""
    return write_bytes_atomic(summary_path(out), summary_bytes(summary))


def summary_bytes(summary: RunSummary) -> bytes:
    """The bytes of ``OUT/summary.json``."""
    return canonical_json(summary.as_dict()).encode()


def read_summary(out: PathLike) -> dict:
    """``OUT/summary.json`` as plain data."""
    path = summary_path(out)
    doc = read_json(path, "run summary")
    if not isinstance(doc, dict) or doc.get("schema_version") != SUMMARY_SCHEMA_VERSION:
        raise ValueError(f"{path}: not a run summary of schema version {SUMMARY_SCHEMA_VERSION}")
    return doc
