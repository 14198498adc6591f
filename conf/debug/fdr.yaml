# @package _global_
defaults:
  - override /logger: none
  - override /callbacks: none
# fast_dev_run: one train and one val batch, no checkpoints or loggers written
trainer:
  fast_dev_run: true
  enable_progress_bar: false
