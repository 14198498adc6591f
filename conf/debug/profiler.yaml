# @package _global_
trainer:
  max_epochs: 1
  limit_train_batches: 20
  limit_val_batches: 2
  profiler: simple
