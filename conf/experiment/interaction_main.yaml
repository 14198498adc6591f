# @package _global_
# Real data: INTERACTION drone recordings (10 Hz, T_h=10, T_f=30, R=7 steps 0.5 s apart), LAformer nuScenes preset
# with K=6, B=6. CPU recipe: two locations (an intersection and a roundabout; train/val split by recording), one
# window every 20 s along each moving vehicle's track: about 3,100 training and 830 validation scenarios, 3 epochs.
defaults:
  - override /data: interaction
  - override /model: laformer_nuscenes
  - override /head: ret_c
  - override /scheduler: step_interaction_main

K: 6
B: 6
data:
  source:
    hop: 200
    min_target_displacement: 1.0
    locations: [DR_USA_Intersection_MA, DR_USA_Roundabout_FT]
trainer:
  max_epochs: 3
optimizer:
  lr: 1.0e-3
