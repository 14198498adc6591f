# @package _global_
trainer:
  max_epochs: 50
  overfit_batches: 1
