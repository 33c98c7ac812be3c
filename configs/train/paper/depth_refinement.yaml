# The paper's schedule for stage 4 of 4: the depth refinement for 15 epochs
# and 4 more at 1e-5, read as 15 epochs at 1e-4 then 4 at 1e-5 (19 in all;
# the official config, ../depth_refinement.yaml, runs the last 4 epochs
# only, at 1e-5 with StepLR(15)); an epoch is one pass over the samples.
# Shards as for ../depth_refinement.yaml (its comments), by the official split:
# --sequences official-train for --shards, --sequences official-val for --val-shards.
extends: ../depth_refinement.yaml
init_from: runs/paper/mask_refinement/model_best.pth
optimizer:
  lr: 1.0e-4
  lr_step_epochs: 15             # 1e-4 for epochs 1-15, then 1e-5 for 16-19
  lr_decay: 0.1
trainer:
  epochs: 19
  steps_per_epoch: null          # one pass over the training shards
