"""Per-chunk stages in the graph: which planned frames form a chunk, and what a consumer of one frame depends on.

A per-chunk task (``StageSpec.scope == "chunk"``) covers ``chunk_frames``
consecutive planned frames of a sequence and takes the inputs of each of
them. What it gives for a frame depends only on that frame's inputs, so a
frame task that reads the chunk for frame t is keyed (and is partial) by the
inputs of t alone (:func:`frames_inputs`): a change or failure elsewhere in
the chunk recomputes the chunk, not the consumers of its other frames.
"""

from __future__ import annotations

from typing import Any, Mapping, MutableMapping, Sequence


def chunks(frames: Sequence[int], size: int) -> list[tuple[int, ...]]:
    """``frames`` (a sequence's planned frames, in order) cut into runs of ``size`` (the last may be shorter)."""
    ordered = tuple(frames)
    return [ordered[i : i + size] for i in range(0, len(ordered), size)]


def chunk_index(
    memo: MutableMapping[tuple[str, int], Mapping[int, tuple[int, ...]]], plan: Any, sequence: str, size: int
) -> Mapping[int, tuple[int, ...]]:
    """Frame -> the chunk holding it, for ``sequence`` of ``plan`` (a ``RunPlan``) cut by ``size``; kept in ``memo``."""
    if (sequence, size) not in memo:
        seq = next(s for s in plan.sequences if s.name == sequence)
        memo[(sequence, size)] = {f: c for c in chunks(seq.frames, size) for f in c}
    return memo[(sequence, size)]


def frames_inputs(chunk: Any, frames: Sequence[int]) -> list[Any]:
    """The ids of the deps of a per-chunk task (a ``Task``) that ``frames`` of it read, in its deps' order."""
    used = sorted({i for f in frames for i in chunk.frame_deps[chunk.frames.index(f)]})
    return [chunk.deps[i].id for i in used]


def within_tag(dep: Any) -> str:
    """What enters a consumer's key beside those inputs: which frames of the chunk it reads (a ``Dep``)."""
    return f"|within:{','.join(map(str, dep.within))}"
