# The default callbacks plus what a run that trains until validation stops improving needs: EarlyStopping on
# val/minADE, and every epoch's checkpoint kept under checkpoints/ladder/ (a ladder of training budgets).
defaults:
  - default
  - _self_

early_stopping:
  _target_: lightning.pytorch.callbacks.EarlyStopping
  monitor: val/minADE
  mode: min
  min_delta: 0.01  # metres: about 1 % of a converged SUMO minADE (~0.84 m); experiments on smaller errors lower it
  patience: 3
ladder:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints/ladder
  filename: "epoch{epoch:03d}"  # epochs counted from 0: epoch003.ckpt holds 4 epochs of training
  every_n_epochs: 1
  save_top_k: -1
  auto_insert_metric_name: false
