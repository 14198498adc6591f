# @package _global_
# The paper's nuScenes setting on the embedded SUMO data: LAformer (nuScenes preset), K=5, B=6, R=7 at 2 Hz.
# CPU recipe (2 cores): 3,000 training scenarios (21,000 step samples) x 4 epochs, about 15 minutes per run.
# Sweep the heads with -m head=none,ret_s,ret_c.
defaults:
  - override /data: sumo
  - override /model: laformer_nuscenes
  - override /head: ret_c
  - override /scheduler: step_sumo_main

K: 5
B: 6
data:
  limit_train: 3000
trainer:
  max_epochs: 4
optimizer:
  lr: 1.0e-3
