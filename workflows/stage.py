"""The stage contract: how a pipeline describes its stages to the engine that runs them.

A pipeline (``datagen``'s, or a test's toy one) declares each stage as a :class:`StageSpec`: what it needs from
other stages (and from which neighbouring frames), which config sections
change its result, and how to compute, save and load it. A runner (the dask
graph in ``workflows``, or its in-process ``--workers 0`` executor) only
arranges these specs: it knows nothing of instances or depth, and the stages
know nothing of dask or caching.

The ``context`` a runner passes to ``compute`` (``workflows.RunContext``) is
small and picklable and offers:

* ``context.config``: the run's config object; ``context.device``;
  ``context.dataset``, ``context.out_dir``;
* ``context.resource(name, *key)``: a per-process resource the pipeline
  supplies (datagen: its sequence readers, :mod:`datagen.run_resources`),
  opened once per process;
* ``context.model(name, factory, *key_parts)``: a model built by ``factory()``
  once per process (per name, device and key parts), never pickled;
* ``context.atomic_output(path)``: a context manager yielding a temporary
  path that becomes ``path`` (relative to ``out_dir`` or absolute) only when
  the block succeeds, for stages that write user-facing outputs.

Rules for stage authors: ``compute`` is a pure function of its inputs, the
dataset files ``source_files`` names and the config sections listed (that is
what makes caching and resuming correct); everything referenced by a spec is importable at module
level (functions, ``functools.partial`` of them), because specs travel to
worker processes by reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Literal, Mapping, Optional, Sequence

FRAME_SCOPE = "frame"
SEQUENCE_SCOPE = "sequence"
CHUNK_SCOPE = "chunk"
SCOPES = (FRAME_SCOPE, SEQUENCE_SCOPE, CHUNK_SCOPE)


@dataclass(frozen=True)
class StageInput:
    """A dependency on another stage's result for frames ``t + offset``.

    Attributes:
        stage: name of the stage whose result is needed.
        offsets: frame-id offsets relative to the frame being computed, in
            units of frames (e.g. ``(-1, 0, 1)`` for the match stage). The
            runner scales them by the data dilation. Ignored for a
            per-sequence stage, which gets the input of every frame processed.
        optional: the stage runs without these inputs where they are missing.
            An input frame the sequence does not have (a sequence end) is
            simply absent, and the result is cached as usual. An input that
            failed or was skipped is absent too, but then the result is
            *partial*: it is passed on to the stages that consume it and
            written to the outputs, yet never cached, so the next run
            (after the cause is fixed) computes it again with every input.
            When False, a missing frame skips the task at planning time and
            a failed or skipped input skips it at run time, with the reason.
            For a per-sequence stage the offsets are ignored: it gets the
            input of every frame processed.
    """

    stage: str
    offsets: tuple[int, ...] = (0,)
    optional: bool = False


@dataclass(frozen=True)
class StageSpec:
    """One stage, computed per frame or once per sequence.

    Attributes:
        name: stage name, e.g. ``"instances"``; also a folder name in the cache.
        inputs: the stage results it consumes.
        config_sections: config sections whose values change this stage's
            result: top-level names (``"moving"``) or dotted paths
            (``"perceptual.ssim"``). The cache key also covers its inputs'
            keys, so a change upstream invalidates everything downstream.
        compute: ``compute(context, sequence, frame_id, inputs) -> result``
            where ``inputs`` maps ``(stage, frame_id)`` to results and
            ``frame_id`` is None for a per-sequence stage and the chunk's
            frame ids (a tuple, in order) for a per-chunk stage. ``context``
            is described in this module's docstring.
        save: ``save(result, path)`` writes the result to exactly ``path``
            (a temporary name ending with ``suffix``; the runner fsyncs it and
            renames it into place).
        load: ``load(path) -> result``.
        suffix: file suffix of saved results, e.g. ``".npz"``.
        scope: ``"frame"`` (one task per frame), ``"sequence"`` (one task
            per sequence, e.g. the export of masks and index_mask.json) or
            ``"chunk"``: one task per ``chunk_frames`` consecutive planned
            frames of a sequence, whose inputs are those of each of its
            frames (offsets from each), so that work over many frames'
            small results (e.g. tracks) is done once per chunk and is no
            serial barrier. A per-frame stage that consumes a per-chunk one
            gets the result of the chunk holding ``t + offset`` under
            ``(stage, first frame of that chunk)``; the task's id names that
            first frame. What a chunk gives for a frame must depend only on
            that frame's inputs: a consumer's cache key (and whether it is
            partial) follows those, not the whole chunk's.
        chunk_frames: planned frames per chunk (per-chunk stages only).
        version: bump it when the stage's code changes its results, so that
            cached results of the old code are not reused.
        source_files: for a per-frame stage,
            ``source_files(context, sequence, frame_id) -> paths`` of the
            dataset files ``compute`` reads itself (images, poses,
            calibration, instance PNGs; not what it gets through ``inputs``).
            Their size and modification time enter the cache key, so a file
            rewritten in place recomputes the frames that read it and what
            depends on them (``workflows.fingerprint``). None: the stage
            reads no dataset file. Per-sequence stages have no such hook:
            their key covers their inputs' keys.
    """

    name: str
    inputs: tuple[StageInput, ...]
    config_sections: tuple[str, ...]
    compute: Callable[[Any, str, Optional[int], Mapping[tuple[str, Optional[int]], Any]], Any]
    save: Callable[[Any, Path], None]
    load: Callable[[Path], Any]
    suffix: str = ".npz"
    scope: Literal["frame", "sequence", "chunk"] = FRAME_SCOPE
    version: str = "1"
    source_files: Optional[Callable[[Any, str, int], Sequence[Path]]] = None
    chunk_frames: int = 0

    def __post_init__(self) -> None:
        if self.scope not in SCOPES:
            raise ValueError(f"stage {self.name}: scope must be 'frame', 'sequence' or 'chunk', got {self.scope!r}")
        if (self.scope == CHUNK_SCOPE) != (self.chunk_frames > 0):
            raise ValueError(f"stage {self.name}: chunk_frames > 0 goes with scope 'chunk', got {self.chunk_frames}")
        if not self.suffix.startswith("."):
            raise ValueError(f"stage {self.name}: suffix must start with '.', got {self.suffix!r}")
        if self.source_files is not None and self.scope != FRAME_SCOPE:
            raise ValueError(f"stage {self.name}: source_files is for per-frame stages")
