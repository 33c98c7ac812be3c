"""The match from per-frame summaries decides as the match from masks and maps, record for record."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from datagen.config import MatchConfig, MovingConfig
from datagen.stages.matching import decide_keyframe
from datagen.stages.track_pooling import decide_chunk, decide_from_links, frame_links
from datagen.stages.types import Instances, MovingEvidence

H, W = 48, 64


def _frame(rng: np.random.Generator, t: int, tracks: list) -> tuple[Instances, MovingEvidence]:
    """Boxes drifting over time (some disappear), random classes, random moving and evidence maps."""
    masks, classes = [], []
    for y, x, h, w, vy, vx, cls in tracks:
        if rng.random() < 0.15:
            continue  # a missed detection: tracks break
        m = np.zeros((H, W), bool)
        y0, x0 = int(y + vy * t) % (H - h), int(x + vx * t) % (W - w)
        m[y0 : y0 + h, x0 : x0 + w] = rng.random((h, w)) < 0.9
        masks.append(m)
        classes.append(cls)
    n = len(masks)
    inst = Instances(
        np.array(masks, bool).reshape(n, H, W),
        tuple(classes),
        rng.random(n).astype(np.float32),
        rng.permutation(np.arange(1, n + 1)).astype(np.int64),
    )
    z = np.zeros((H, W), np.float32)
    zb = np.zeros((H, W), bool)
    moving = rng.random((H, W)) < rng.random()
    evidence = rng.random((H, W)) < 0.8
    return inst, MovingEvidence(z, zb, z, zb, z, zb, moving, evidence)


def _sequence(seed: int, frames: int, dilation: int):
    rng = np.random.default_rng(seed)
    tracks = [
        (rng.integers(0, 30), rng.integers(0, 40), rng.integers(4, 14), rng.integers(4, 18))
        + (rng.normal(0, 1.5), rng.normal(0, 2.5), str(rng.choice(["car", "pedestrian"])))
        for _ in range(rng.integers(0, 7))
    ]
    data = {f * dilation: _frame(rng, f, tracks) for f in range(frames)}
    for f in rng.choice(list(data), size=2, replace=False):
        del data[int(f)]  # failed stages: absent neighbours inside the sequence
    return data


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("track_frames", [1, 3, 10])
@pytest.mark.parametrize("mutual", [False, True])
def test_summaries_decide_as_masks(seed, track_frames, mutual):
    dilation = 1 + seed % 2
    data = _sequence(seed, 24, dilation)
    moving = dataclasses.replace(MovingConfig(), min_evidence_pixels=[0, 1, 30][seed % 3])
    if seed % 2:
        moving = dataclasses.replace(moving, ratio_over="mask")
    match = dataclasses.replace(MatchConfig(), track_frames=track_frames, mutual=mutual, iou_threshold=0.2)
    # Every pooling option reaches the summaries' path too (weighting, min_ratios).
    match = dataclasses.replace(match, weighting=["none", "iou"][(seed // 2) % 2], min_ratios=1 + seed % 3)
    links = {
        f: frame_links(f, inst, ev, data[f + dilation][0] if f + dilation in data else None)
        for f, (inst, ev) in data.items()
    }
    chunk = decide_chunk(sorted(data), links, dilation, moving, match)
    for f in sorted(data):
        want = decide_keyframe(data, f, dilation, moving, match)
        records, prev, nxt = decide_from_links(links, f, dilation, moving, match)
        assert records == want.result.records
        assert (prev, nxt) == (want.previous, want.next)
        assert chunk[f] == (records, prev, nxt)
