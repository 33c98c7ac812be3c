# The pipeline without pretrained weights: precomputed instance PNGs,
# classical depth (cost-volume best step + OpenCV semi-global stereo) and the
# weight-free SSIM error. Thresholds are in that error's units.
#
# The moving rule here is the paper's 2-of-3 with the improvements measured
# in docs/mask-rule.md (tuned on synthetic tuning seeds, tested on others):
# occlusion-aware errors, minimum over the temporal frames, an inverse-depth
# test instead of the ratio, the rule applied to each instance's statistics,
# far evidence for small and far instances and the decision pooled over each
# instance's track. The paper's rule is configs/classical-paper-rule.yaml.
data:
  layout: kitti
  target_size: [256, 512]
  poses: poses
instances:
  backend: files
  files:
    dir: instances
    class_map: {1: car, 2: pedestrian}
depth:
  backend: classical
  classical:
    stereo: sgbm
    subpixel: true
    aggregation: box
    aggregation_window: 9          # average the 3x3-SSIM cost over 9x9 pixels before the best step
    temporal_cost: weighted        # the paper's C
    min_cost_margin: 0.08          # flat volumes (no texture, no parallax) give no D_t
perceptual:
  backend: ssim
  ssim:
    stereo_threshold: 0.1          # t1 in (1 - SSIM)/2 units
    temporal_threshold: 0.12       # t2
moving:
  depth_test: inverse_difference   # paper: ratio (depth_ratio_threshold 1.5)
  inverse_depth_threshold: 0.014   # 1/m, on the instance's median |1/D_t - 1/D_t^S|
  min_votes: 2                     # 2 of 3 (paper)
  temporal_reduction: min          # paper: mean
  occlusion: static_depth          # paper: none
  occlusion_tolerance: 0.1
  pooling: instance                # paper: pixel
  pool_min_instance_pixels: 100    # smaller instances get no pooled vote: two temporal frames do not resolve them
  min_evidence_pixels: 1           # (with the line above: the former min_evidence_pixels 100) far evidence decides small ones
  far_frames: 4                    # far evidence: per-instance depth sweeps over t-4 .. t+4 (docs/mask-rule.md)
  far_min_flow: 2.0                # for instances moving less than 2 px (static scene) to t-1 / t+1
  far_ratio_threshold: 1.25        # moving when the temporal and stereo depths differ by more than 25%
match:
  iou_threshold: 0.25
  moving_ratio_threshold: 0.5      # paper 0.4; with instance pooling ratios are 0 or 1 (0.5: a majority)
  track_frames: 10                 # the majority over the instance's track of linked matches, t-10 .. t+10
runtime:
  device: auto
