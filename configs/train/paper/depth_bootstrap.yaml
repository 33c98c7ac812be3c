# The paper's schedule (section 4) for stage 1 of 4, beside the official one
# (../depth_bootstrap.yaml, the same here): 70 epochs, lr 1e-4, 1e-5 after
# epoch 65; an epoch is one pass over the training samples.
# Shards as for ../depth_bootstrap.yaml (its comments), by the official split:
# --sequences official-train for --shards, --sequences official-val for --val-shards.
extends: ../depth_bootstrap.yaml
optimizer:
  lr: 1.0e-4
  lr_step_epochs: 65             # 1e-4 for epochs 1-65, then 1e-5
  lr_decay: 0.1
trainer:
  epochs: 70
  steps_per_epoch: null          # one pass over the training shards
