# @package _global_
# The paper's Argoverse setting on the embedded SUMO data: 10 Hz, T_h=16 (1.6 s), T_f=30, R=5, K=6, LAformer
# Argoverse preset (hidden 128, 3 fusion layers, lane loss weight 10).
defaults:
  - override /data: sumo_av
  - override /model: laformer_argoverse
  - override /head: ret_c
  - override /scheduler: step_sumo_av_main

K: 6
B: 4
trainer:
  max_epochs: 6
optimizer:
  lr: 1.0e-3
