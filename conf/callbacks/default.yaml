model_checkpoint:  # the best epoch by val/minADE: what the final validation and metrics.json read
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch{epoch:03d}"
  monitor: val/minADE
  mode: min
  save_top_k: 1
  auto_insert_metric_name: false
last_checkpoint:  # checkpoints/last.ckpt at every epoch's end, improved or not: what resume continues from
  _target_: retrospect.callbacks.last_checkpoint.LastCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
learning_rate_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
progress_bar:
  _target_: lightning.pytorch.callbacks.TQDMProgressBar
  refresh_rate: 20
model_summary:
  _target_: lightning.pytorch.callbacks.RichModelSummary
  max_depth: 2
rng_state:  # generators in the checkpoint: resume draws what an uninterrupted run would
  _target_: retrospect.callbacks.rng_state.RngStateCheckpoint
plateau_resume:  # a resumed ReduceLROnPlateau takes the step of its checkpoint's epoch, as an uninterrupted run did
  _target_: retrospect.callbacks.plateau_resume.PlateauStepOnResume
rollout_steps_layout:  # TensorBoard CUSTOM SCALARS: val/minADE/step1..R on one chart
  _target_: retrospect.callbacks.custom_scalars.RolloutStepsLayout
