"""Acceptance of the mask generator (issue 13) on fresh synthetic sequences from `datagen synth`.

configs/classical.yaml (files instances, classical depth, weight-free SSIM
error, the improved moving rule with far evidence and track pooling) must
reach, on EACH of three seeds never used for a decision (tuning: 0-7, 10, 13,
14; docs/mask-rule.md), over 24 frames at 256 x 512 and every instance-frame
of at least ``MIN_PIXELS`` (20) pixels:

* pixel IoU against the GT moving mask >= 0.9,
* moving instance recall (>= 50% of an instance-frame covered) >= 0.85,
* parked rejection (>= 90% of an instance-frame not covered) >= 0.95,

and its figures over instance-frames of at least ``LARGE_PIXELS`` (256,
16 x 16) must not be below those of the same config with issue 13's options
off (far evidence and track pooling: the rule before them). Both runs share
one stage cache, so the depth of a seed is computed once. The official
loader conventions are checked on the same outputs.
"""

import json

import numpy as np
import pytest
from helpers.mask_cli import build

from datagen.masks.evaluation import evaluate_masks, format_table
from datagen.synth import synthesize

TEST_SEEDS = (30, 31, 32)  # never tuned on
FRAMES = 24
SIZE = (256, 512)  # configs/classical.yaml's target size
MIN_PIXELS, LARGE_PIXELS = 20, 256
MIN_IOU, MIN_RECALL, MIN_REJECTION = 0.9, 0.85, 0.95
OPTIONS_OFF = ["--set", "moving.far_frames=0", "--set", "match.track_frames=1"]


@pytest.fixture(scope="module", params=TEST_SEEDS, ids=lambda s: f"seed{s}")
def seed_run(request, tmp_path_factory):
    seed = request.param
    root = tmp_path_factory.mktemp(f"accept_{seed}")
    dataset, out, before = root / "dataset", root / "masks", root / "before"
    synthesize(dataset, frames=FRAMES, seed=seed, size=SIZE)
    cache = ["--set", f"workflow.work_dir={root / 'work'}", "--set", "export.previews=false"]
    assert build(dataset, out, *cache, small=False) == 0
    assert build(dataset, before, *cache, *OPTIONS_OFF, small=False) == 0
    return seed, dataset, out, before


def test_figures_on_unseen_seeds(seed_run):
    seed, dataset, out, _ = seed_run
    result = evaluate_masks(out, dataset, ["00"], min_pixels=MIN_PIXELS)
    print(f"\nseed {seed}\n{format_table(result)}")
    f = result.overall.figures()
    assert f["iou"] >= MIN_IOU, f
    assert f["instance_recall"] >= MIN_RECALL, f
    assert f["parked_rejection"] >= MIN_REJECTION, f


def test_large_instances_not_worse_than_without_the_options(seed_run):
    _, dataset, out, before = seed_run
    after = evaluate_masks(out, dataset, ["00"], min_pixels=LARGE_PIXELS).overall.figures()
    base = evaluate_masks(before, dataset, ["00"], min_pixels=LARGE_PIXELS).overall.figures()
    for key in ("instance_recall", "parked_rejection"):
        assert after[key] >= base[key], (key, after, base)


def test_official_loader_conventions(seed_run):
    _, _, out, _ = seed_run
    seq = out / "sequences" / "00"
    index = json.loads((seq / "index_mask.json").read_text())
    assert list(index) == [str(int(i)) for i in range(FRAMES)]
    for key, has_object in index.items():
        mask = np.load(seq / "mvobj_mask" / f"{int(key):06d}.npy")
        assert mask.shape == SIZE and mask.dtype == bool and bool(mask.any()) == has_object
