# @package _global_
# The recipe shared by the *_retro experiments (stage 2 of two): the baseline's predictor stays fixed
# (system.predictor_checkpoint=<baseline run>/checkpoints/last.ckpt) and only the retrospection head trains, on all
# training rollouts; the frozen predictor's outputs are cached per sample after the first epoch.
defaults:
  - override /scheduler: step_two_stage

head:
  dim: 128
  num_layers: 2
system:
  freeze_predictor: true
  predictor_checkpoint: null  # required for a trained predictor: the baseline run's checkpoint
trainer:
  max_epochs: 20
optimizer:
  lr: 1.0e-3
