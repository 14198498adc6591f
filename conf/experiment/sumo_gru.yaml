# @package _global_
# The default SUMO data with the light map-free GRU predictor: a cheap stand-in for ablations on CPU (about
# 3 minutes per run), e.g. -m head=ret_s,ret_c B=1,2,4,6.
defaults:
  - override /data: sumo
  - override /model: gru
  - override /head: ret_c
  - override /scheduler: step  # StepLR: the learning rate times 0.3 after 4 epochs

K: 5
B: 6
trainer:
  max_epochs: 6
optimizer:
  lr: 1.0e-3
