# Stage 3 of 4: refine the MaskModule with the depth of both cost volumes
# (eq. 8: M L'^S + (1 - M) L'^T + L_mask; D on C and D^S on C^S without
# gradients). Official: configs/train/monorec/monorec_mask_ref.json.
# KITTI shards by the official split (docs/kitti.md; the validation target
# is the annotated depth of `datagen import-kitti-depth`):
#   datagen build-masks --config configs/paper.yaml --set depth.monorec.checkpoint=runs/depth_bootstrap/model_best.pth
#       --dataset KITTI --sequences official-train official-val --out masks
#   datagen build-shards --config configs/paper.yaml --dataset KITTI --sequences official-train --masks masks --out mask_shards/train
#   datagen build-shards --config configs/paper.yaml --dataset KITTI --sequences official-val --masks masks --out mask_shards/val
#   monorec train --config configs/train/mask_refinement.yaml --shards mask_shards/train --val-shards mask_shards/val --out runs/mask_refinement
stage: mask_refinement
init_from: runs/mask_bootstrap/model_best.pth    # DepthModule + MaskModule
model:
  pretrained_resnet: imagenet    # torchvision's ImageNet ResNet-18 (the paper's; torch's hub cache, fetched once)
  augmentation: depth            # flips, undone on mask and depths
  freeze: [depth]
data:
  only_moving: true
  batch_size: 4
loss:
  mask_weight: 1.0               # L_mask
  stereo_border: 3
optimizer:
  type: Adam
  lr: 1.0e-4
  amsgrad: true
  lr_step_epochs: 40
  lr_decay: 0.1
trainer:
  epochs: 1
  steps_per_epoch: 9600          # official len_epoch
  monitor: loss
  monitor_mode: min
