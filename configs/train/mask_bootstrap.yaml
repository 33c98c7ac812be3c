# Stage 2 of 4: bootstrap the MaskModule on the auxiliary masks made with the
# bootstrapped DepthModule (`datagen build-masks --set depth.backend=monorec
# --set depth.monorec.checkpoint=<depth_bootstrap>/model_best.pth`, then
# `datagen build-shards --masks`). Official: configs/train/monorec/monorec_mask.json.
# KITTI shards by the official split (docs/kitti.md; the validation target
# is the annotated depth of `datagen import-kitti-depth`):
#   datagen build-masks --config configs/paper.yaml --set depth.monorec.checkpoint=runs/depth_bootstrap/model_best.pth
#       --dataset KITTI --sequences official-train official-val --out masks
#   datagen build-shards --config configs/paper.yaml --dataset KITTI --sequences official-train --masks masks --out mask_shards/train
#   datagen build-shards --config configs/paper.yaml --dataset KITTI --sequences official-val --masks masks --out mask_shards/val
#   monorec train --config configs/train/mask_bootstrap.yaml --shards mask_shards/train --val-shards mask_shards/val --out runs/mask_bootstrap
stage: mask_bootstrap
init_from: runs/depth_bootstrap/model_best.pth   # its DepthModule rides along, frozen
model:
  pretrained_resnet: imagenet    # torchvision's ImageNet ResNet-18 (the paper's; torch's hub cache, fetched once)
  augmentation: mask             # random resized crops (area 0.8-1, aspect 1.9-2.1) and flips
  freeze: [depth]
data:
  only_moving: true              # frames with a moving object (official index masks)
  batch_size: 4
loss:
  moving_pixel_ratio: null       # BCE class weights from the training shards' manifest
optimizer:
  type: Adam
  lr: 1.0e-4
  amsgrad: true
  lr_step_epochs: 40             # official StepLR(40): no decay within 15 epochs
  lr_decay: 0.1
trainer:
  epochs: 15
  steps_per_epoch: 9600          # official len_epoch
  monitor: loss
  monitor_mode: min
