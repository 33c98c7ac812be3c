# Stage 4 of 4: refine the DepthModule on the masked cost volume C (1 - M)
# with the static-stereo prior D^S inside the mask (eq. 9, gamma = 4).
# Official: configs/train/monorec/monorec_depth_ref.json.
# KITTI shards by the official split (docs/kitti.md; the validation target
# is the annotated depth of `datagen import-kitti-depth`):
#   datagen build-masks --config configs/paper.yaml --set depth.monorec.checkpoint=runs/depth_bootstrap/model_best.pth
#       --dataset KITTI --sequences official-train official-val --out masks
#   datagen build-shards --config configs/paper.yaml --dataset KITTI --sequences official-train --masks masks --out mask_shards/train
#   datagen build-shards --config configs/paper.yaml --dataset KITTI --sequences official-val --masks masks --out mask_shards/val
#   monorec train --config configs/train/depth_refinement.yaml --shards mask_shards/train --val-shards mask_shards/val --out runs/depth_refinement
stage: depth_refinement
init_from: runs/mask_refinement/model_best.pth   # DepthModule + refined MaskModule
model:
  pretrained_resnet: imagenet    # torchvision's ImageNet ResNet-18 (the paper's; torch's hub cache, fetched once)
  augmentation: depth
  freeze: [mask]
data:
  only_moving: false             # every frame
  batch_size: 8
loss:
  stereo_prior_weight: 4.0       # gamma
  mask_threshold: 0.5
  use_stereo_frame: true
optimizer:
  type: Adam
  lr: 1.0e-5
  amsgrad: true
  lr_step_epochs: 15             # official StepLR(15): no decay within 4 epochs
  lr_decay: 0.1
trainer:
  epochs: 4
  steps_per_epoch: null
  monitor: abs_rel
  monitor_mode: min
