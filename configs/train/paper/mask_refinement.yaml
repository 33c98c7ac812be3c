# The paper's schedule for stage 3 of 4: the mask refinement for 32 epochs of
# one pass over the training samples each (the official config: one epoch of
# 9600 steps, ../mask_refinement.yaml); lr 1e-4 throughout (the official rate).
# Shards as for ../mask_refinement.yaml (its comments), by the official split:
# --sequences official-train for --shards, --sequences official-val for --val-shards.
extends: ../mask_refinement.yaml
init_from: runs/paper/mask_bootstrap/model_best.pth
optimizer:
  lr: 1.0e-4
  lr_step_epochs: 32             # no decay within the 32 epochs
trainer:
  epochs: 32
  steps_per_epoch: null          # one pass over the training shards
