"""configs/paper.yaml and configs/classical-paper-rule.yaml set every moving and match key to the paper's value.

The table is the one of docs/mask-rule.md ("The paper's rule, key by key").
Keys the paper has no counterpart for take their no-op value; keys that have
no effect with the paper's other values (``UNUSED``) are set to their
defaults. Every key of the two sections must be in the table, so a new key
needs a paper value before it lands.
"""

import dataclasses
from pathlib import Path

import pytest
import yaml

from datagen.config import MatchConfig, MovingConfig, load_pipeline_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

UNUSED = object()  # no effect given the paper's other values: the default

PAPER = {
    "moving": {
        "depth_ratio_threshold": 1.5,  # t3
        "min_votes": 2,  # 2 of 3
        "temporal_reduction": "mean",
        "ratio_over": "mask",  # "more than 40% moving pixels"
        "min_evidence_pixels": 0,  # no minimum
        "min_valid_criteria": 2,  # invalid criteria never vote: 2 of 3 stays reachable
        "occlusion": "none",
        "occlusion_tolerance": UNUSED,
        "depth_test": "ratio",
        "inverse_depth_threshold": UNUSED,
        "min_texture": 0.0,
        "pooling": "pixel",
        "pool_min_pixels": UNUSED,
        "pool_min_instance_pixels": UNUSED,
        "silhouette": False,
        "silhouette_threshold": UNUSED,
        "silhouette_erosion": UNUSED,
        "silhouette_disparity_tolerance": UNUSED,
        "silhouette_min_pixels": UNUSED,
        "far_frames": 0,  # t-1, t+1 only
        "far_min_flow": UNUSED,
        "far_ratio_threshold": UNUSED,
        "far_min_margin": UNUSED,
        "far_steps": UNUSED,
        "far_min_pixels": UNUSED,
        "far_max_pixels": UNUSED,
        "far_min_width": UNUSED,
        "residual_max_pixels": 0,  # no static residual
        "residual_threshold": UNUSED,
    },
    "match": {
        "iou_threshold": 0.25,
        "moving_ratio_threshold": 0.4,  # accepted above 40%
        "track_frames": 1,  # itself and its matches in t-1, t+1
        "mutual": False,  # the best match, mutual or not
        "weighting": "none",  # the plain mean over itself and its matches
        "min_ratios": 1,  # one ratio (its own or a match's) decides
    },
}
SECTIONS = {"moving": MovingConfig, "match": MatchConfig}


def test_the_table_covers_every_key():
    for name, cls in SECTIONS.items():
        assert set(PAPER[name]) == {f.name for f in dataclasses.fields(cls)}, name


@pytest.mark.parametrize("config", ["paper.yaml", "classical-paper-rule.yaml"])
def test_every_key_has_the_papers_value(config):
    raw = yaml.safe_load((CONFIGS / config).read_text())
    loaded = load_pipeline_config(CONFIGS / config)
    for name, cls in SECTIONS.items():
        # Set in the file itself: neither a default nor a parent config decides the rule.
        assert set(raw[name]) == set(PAPER[name]), (config, name)
        defaults = cls()
        for key, value in PAPER[name].items():
            expected = getattr(defaults, key) if value is UNUSED else value
            assert getattr(getattr(loaded, name), key) == expected, (config, f"{name}.{key}")
