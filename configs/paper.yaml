# The paper's auxiliary-mask pipeline (MonoRec, supplement A).
# Needs pretrained weights: COCO Mask R-CNN, a MonoRec DepthModule checkpoint
# and ImageNet VGG-16 (see docs/configuration.md for where to put them).
# Every key is documented in docs/configuration.md; omitted keys keep defaults.
data:
  layout: kitti
  target_size: [256, 512]        # H, W
  poses: poses_dvso              # MonoRec trains on DVSO poses
  frame_count: 2                 # keyframe t with t-1 and t+1
  dilation: 1
cost_volume:
  inv_depth_min_max: [0.33, 0.0025]   # 3.03 m .. 400 m
  depth_steps: 32
  alpha: 10.0
instances:
  backend: maskrcnn
  maskrcnn:
    weights: null                # null = torch hub cache (maskrcnn_resnet50_fpn_coco-bf2d0c1e.pth)
    classes: [person, bicycle, car, motorcycle, bus, train, truck]
    score_threshold: 0.5
    mask_threshold: 0.5
depth:
  backend: monorec
  monorec:
    checkpoint: null             # path to a MonoRec depth checkpoint (required)
perceptual:
  backend: vgg16
  vgg16:
    weights: null                # null = torch hub cache (vgg16-397923af.pth)
    layers: 9
    stereo_threshold: 12.0       # pe_stereo(x, D_t) > 12
    temporal_threshold: 8.0      # mean_t' pe_t'(x, D_t^S) > 8
moving:
  # Every moving and match key, set here so that no default or parent config changes the rule.
  depth_ratio_threshold: 1.5     # t3: max(D_t/D_t^S, D_t^S/D_t) > 1.5
  min_votes: 2                   # 2 of 3
  temporal_reduction: mean       # mean over the temporal frames
  ratio_over: mask               # "more than 40 percent moving pixels" of the instance's mask
  min_evidence_pixels: 0         # the paper has no minimum
  min_valid_criteria: 2          # the networks' criteria are valid everywhere: 2 of 3 needs 2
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
runtime:
  device: auto
