"""Which frames of which sequences a run processes."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Mapping, Optional, Sequence


@dataclass(frozen=True)
class SequencePlan:
    """The frames of one sequence.

    Attributes:
        name: sequence name.
        frames: frame ids to process (every stage runs for these).
        available: every frame id the dataset has for the sequence; inputs
            of neighbouring frames outside ``frames`` are computed when they
            exist here, and count as absent (sequence ends) when they do not.
        identities: frame id -> text that says what the unit is when its id
            alone does not: in a plan whose units are not frames (e.g. the
            shard indices of ``datagen build-shards``, whose text names the
            samples a shard holds). It enters the cache key of every frame
            task of that unit, so a unit whose identity changed is computed
            again and the others stay cached; units without one keep their
            usual key.
    """

    name: str
    frames: tuple[int, ...]
    available: tuple[int, ...]
    identities: Mapping[int, str] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        missing = sorted(set(self.frames) - set(self.available))
        if missing:
            raise ValueError(f"sequence {self.name}: frames {missing[:5]} are not in the dataset")
        unknown = sorted(set(self.identities) - set(self.available))
        if unknown:
            raise ValueError(f"sequence {self.name}: identities of frames {unknown[:5]} that are not in the dataset")

    def identity(self, frame: int) -> str:
        """The unit's identity text ("" when the frame id says it all)."""
        return self.identities.get(frame, "")


@dataclass(frozen=True)
class RunPlan:
    """The sequences of a run and the frame-id step of temporal offsets.

    Attributes:
        sequences: one plan per sequence, in processing order.
        dilation: multiplies every ``StageInput`` offset (``data.dilation``).
    """

    sequences: tuple[SequencePlan, ...]
    dilation: int = 1

    def __post_init__(self) -> None:
        if self.dilation < 1:
            raise ValueError(f"dilation must be >= 1, got {self.dilation}")
        names = [s.name for s in self.sequences]
        if len(set(names)) != len(names):
            raise ValueError(f"a sequence is listed twice: {names}")

    @staticmethod
    def from_frame_ids(
        frame_ids: dict[str, Iterable[int]],
        frame_range: Optional[tuple[int, int]] = None,
        dilation: int = 1,
    ) -> "RunPlan":
        """Plan every frame of each sequence, or those in ``frame_range``.

        Args:
            frame_ids: sequence name -> the frame ids the dataset has
                (e.g. ``reader.frame_ids``).
            frame_range: ``(first, last)`` frame ids, both included.
            dilation: the data dilation.
        """
        plans = []
        for name, ids in frame_ids.items():
            available = tuple(sorted(set(int(i) for i in ids)))
            frames = available
            if frame_range is not None:
                first, last = frame_range
                frames = tuple(i for i in available if first <= i <= last)
            plans.append(SequencePlan(str(name), frames, available))
        return RunPlan(tuple(plans), dilation)

    @staticmethod
    def from_readers(readers: Sequence, frame_range: Optional[tuple[int, int]] = None, dilation: int = 1) -> "RunPlan":
        """Plan from reader objects: anything with a ``name`` and ``frame_ids``."""
        return RunPlan.from_frame_ids({r.name: r.frame_ids for r in readers}, frame_range, dilation)

    @property
    def frame_count(self) -> int:
        """Frames to process over all sequences."""
        return sum(len(s.frames) for s in self.sequences)
