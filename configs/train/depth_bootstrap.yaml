# Stage 1 of 4: bootstrap the DepthModule on the unmasked cost volume C
# (paper section 3.4, eq. 5; official configs/train/monorec/monorec_depth.json).
# Shards without masks are enough: `datagen build-shards --no-masks`.
# KITTI shards by the official split (docs/kitti.md; the validation target
# is the annotated depth of `datagen import-kitti-depth`):
#   datagen build-shards --config configs/paper.yaml --dataset KITTI --sequences official-train --no-masks --out shards/train
#   datagen build-shards --config configs/paper.yaml --dataset KITTI --sequences official-val --no-masks --out shards/val
#   monorec train --config configs/train/depth_bootstrap.yaml --shards shards/train --val-shards shards/val --out runs/depth_bootstrap
stage: depth_bootstrap
init_from: null                  # fresh DepthModule; the ResNet-18 from model.pretrained_resnet
model:
  pretrained_resnet: imagenet    # torchvision's ImageNet ResNet-18 (the paper's; torch's hub cache, fetched once)
  augmentation: depth            # random flips of keyframe and cost volume
  freeze: []                     # the ResNet stays frozen (model.freeze_resnet)
data:
  target: sparse                 # DVSO inverse depth (the paper trains without LiDAR)
  val_target: gt                 # validation against annotated LiDAR / GT
  only_moving: false
  batch_size: 8
loss:
  ssim_weight: 0.85              # lambda
  sparse_weight: 4.0             # alpha
  smoothness_weight: 0.001       # beta at scale 0 (beta_s = 1e-3 * 2^-s)
  use_stereo_frame: true         # min over t-1, t+1 and the stereo frame
  automask: true
optimizer:
  type: Adam
  lr: 1.0e-4
  amsgrad: true
  lr_step_epochs: 65             # 1e-4 for 65 epochs, then 1e-5
  lr_decay: 0.1
trainer:
  epochs: 70
  steps_per_epoch: null          # one pass over the shards
  monitor: abs_rel
  monitor_mode: min
