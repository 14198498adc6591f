# @package _global_
# A smoke run in about a minute: the light GRU predictor, a slice of the default data, 2 epochs.
defaults:
  - override /model: gru

trainer:
  max_epochs: 2
data:
  limit_train: 256
  limit_val: 128
