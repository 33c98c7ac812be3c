# The paper's schedule for stage 2 of 4: the MaskModule bootstrap for 60
# epochs of one pass over the training samples each (the official config:
# 15 epochs of 9600 steps, ../mask_bootstrap.yaml). The paper gives no
# learning-rate step for this stage: 1e-4 throughout (the official rate).
# Shards as for ../mask_bootstrap.yaml (its comments), by the official split:
# --sequences official-train for --shards, --sequences official-val for --val-shards.
extends: ../mask_bootstrap.yaml
init_from: runs/paper/depth_bootstrap/model_best.pth
optimizer:
  lr: 1.0e-4
  lr_step_epochs: 60             # no decay within the 60 epochs
trainer:
  epochs: 60
  steps_per_epoch: null          # one pass over the training shards
