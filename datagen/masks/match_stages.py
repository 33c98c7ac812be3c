"""The match as three stages: per-frame summaries (links), decisions per chunk of keyframes (tracks), masks (match).

The decision of t pools the moving ratios of its instances' tracks over
t-k .. t+k (``match.track_frames: k``). Reading the masks and maps of 2k+1
frames for every keyframe made the match cost grow with k; here each frame
is summarised once (:class:`~datagen.stages.track_pooling.FrameLinks`: pixel
counts and the IoU with t+1, a few hundred bytes), a per-chunk task decides
:data:`TRACK_CHUNK_FRAMES` keyframes from one read of the summaries of the
chunk and the k frames on each side (:func:`~datagen.stages.track_pooling.decide_chunk`,
the records of :func:`~datagen.stages.matching.decide_keyframe`), and the
per-frame match builds t's aux mask from its chunk's decision and t's
instances. Summaries of neighbours are optional inputs, as the masks and
maps were: a failed neighbour leaves a partial (uncached) chunk.
"""

from __future__ import annotations

from typing import Any, Mapping

from datagen.config import PipelineConfig
from datagen.masks.stage_results import load_decision, load_links, load_tracks, save_decision, save_links, save_tracks
from datagen.stages.matching import accepted_mask
from datagen.stages.track_pooling import FrameLinks, decide_chunk, frame_links
from datagen.stages.types import FrameDecision, MatchResult
from workflows import CHUNK_SCOPE, StageInput, StageSpec

LINKS_STAGE = "links"
TRACKS_STAGE = "tracks"
STAGE_VERSION = "1"
MATCH_STAGE_VERSION = "2"  # 2: from the chunk's decisions (tracks), not from t-k .. t+k's masks and maps
# Keyframes per tracks task: few enough that a chunk waits for little more than its own frames (no serial
# barrier), enough that the 2k summaries around it are read once for many keyframes.
TRACK_CHUNK_FRAMES = 16


def compute_links(ctx: Any, sequence: str, frame_id: int, inputs: Mapping) -> FrameLinks:
    """The keyframe's summary for the match: its instances' pixel counts and their IoU with t+1's."""
    following = frame_id + ctx.config.data.dilation
    after = inputs[("instances", following)] if ("instances", following) in inputs else None
    return frame_links(frame_id, inputs[("instances", frame_id)], inputs[("moving", frame_id)], after)


def compute_tracks(ctx: Any, sequence: str, frames: tuple[int, ...], inputs: Mapping) -> dict:
    """Match and decide every keyframe of a chunk from the summaries of the chunk and t-k .. t+k around it."""
    links = {f: inputs[(s, f)] for s, f in inputs if s == "links"}
    return decide_chunk(frames, links, ctx.config.data.dilation, ctx.config.moving, ctx.config.match)


def compute_match(ctx: Any, sequence: str, frame_id: int, inputs: Mapping) -> FrameDecision:
    """The keyframe's decision (its chunk's, :func:`compute_tracks`) and its aux mask: the accepted instances."""
    chunk = next(inputs[(s, f)] for s, f in inputs if s == TRACKS_STAGE)
    records, previous, following = chunk[frame_id]
    instances = inputs[("instances", frame_id)]
    return FrameDecision(MatchResult(accepted_mask(instances, records), records), previous, following)


def links_spec() -> StageSpec:
    """The links stage: one summary per frame (no config section: counts and IoU only)."""
    return StageSpec(
        LINKS_STAGE,
        (StageInput("instances"), StageInput("moving"), StageInput("instances", (1,), optional=True)),
        (),
        compute_links,
        save_links,
        load_links,
        version=STAGE_VERSION,
    )


def tracks_spec(config: PipelineConfig) -> StageSpec:
    """The tracks stage: per chunk of keyframes, the summaries of the chunk and t-k .. t+k around it."""
    # Each keyframe's own summary and those of t-k .. t+k; optional: sequence ends, failed neighbours.
    window = tuple(range(-config.match.track_frames, config.match.track_frames + 1))
    return StageSpec(
        TRACKS_STAGE,
        (StageInput(LINKS_STAGE, window, optional=True),),
        ("match", "moving.min_evidence_pixels", "moving.ratio_over"),
        compute_tracks,
        save_tracks,
        load_tracks,
        suffix=".txt",
        scope=CHUNK_SCOPE,
        chunk_frames=TRACK_CHUNK_FRAMES,
        version=STAGE_VERSION,
    )


def match_spec() -> StageSpec:
    """The match stage: the keyframe's decision from its chunk, its aux mask from its instances."""
    return StageSpec(
        "match",
        (StageInput(TRACKS_STAGE), StageInput(LINKS_STAGE), StageInput("instances")),
        (),
        compute_match,
        save_decision,
        load_decision,
        version=MATCH_STAGE_VERSION,
    )
