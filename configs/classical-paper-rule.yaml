# classical.yaml with the paper's moving rule exactly (supplement A): per
# pixel, 2 of 3 criteria, mean over the temporal frames, depth ratio > 1.5,
# an instance's moving pixels over its mask pixels, accepted above 40% on
# average over itself and its matches in t-1, t+1. Every moving and match key
# is set below (tests/datagen/test_paper_rule_configs.py checks them against
# the paper's values of docs/mask-rule.md). What is not the paper's is the
# classical backend: its depths are invalid in places (min_cost_margin, the
# SGBM checks), an invalid criterion never votes, and the thresholds t1, t2
# are in the weight-free SSIM error's units (tuned on synthetic seeds 0-2).
extends: classical.yaml
perceptual:
  ssim:
    stereo_threshold: 0.1
    temporal_threshold: 0.06
moving:
  # Every moving and match key, set here so that no default or parent config changes the rule.
  depth_ratio_threshold: 1.5     # t3: max(D_t/D_t^S, D_t^S/D_t) > 1.5
  min_votes: 2                   # 2 of 3
  temporal_reduction: mean       # mean over the temporal frames
  ratio_over: mask               # "more than 40 percent moving pixels" of the instance's mask
  min_evidence_pixels: 0         # the paper has no minimum
  min_valid_criteria: 2          # invalid criteria never vote (backend): 2 valid keep 2 of 3 reachable
  occlusion: none
  occlusion_tolerance: 0.1       # unused (occlusion none)
  depth_test: ratio
  inverse_depth_threshold: 0.012 # unused (depth_test ratio)
  min_texture: 0.0               # errors count everywhere
  pooling: pixel                 # the rule per pixel
  pool_min_pixels: 5             # unused (pooling pixel)
  pool_min_instance_pixels: 0    # unused (pooling pixel)
  silhouette: false
  silhouette_threshold: 0.2      # unused (silhouette off)
  silhouette_erosion: 1          # unused
  silhouette_disparity_tolerance: 1.0  # unused
  silhouette_min_pixels: 20      # unused
  far_frames: 0                  # t-1, t+1 only
  far_min_flow: 2.0              # unused (far_frames 0)
  far_ratio_threshold: 1.25      # unused
  far_min_margin: 0.1            # unused
  far_steps: 64                  # unused
  far_min_pixels: 10             # unused
  far_max_pixels: 128            # unused
  far_min_width: 4.0             # unused
  residual_max_pixels: 0         # no static residual
  residual_threshold: 1.1        # unused
match:
  iou_threshold: 0.25            # matches in t-1 / t+1: same class, IoU >= 0.25
  moving_ratio_threshold: 0.4    # accepted when > 40 percent moving pixels on average
  track_frames: 1                # itself and its matches in t-1, t+1
  mutual: false                  # the best match, mutual or not
  weighting: none                # the plain mean over itself and its matches
  min_ratios: 1                  # one ratio (its own or a match's) decides
