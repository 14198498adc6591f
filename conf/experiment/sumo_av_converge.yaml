# @package _global_
# Converged baseline of the paper's Argoverse setting on the embedded SUMO data: 10 Hz, T_h=16 (1.6 s), T_f=30,
# R=5, K=6, LAformer Argoverse preset (hidden 128, 3 fusion layers), trained until validation stops improving.
defaults:
  - converge
  - override /data: sumo_av
  - override /model: laformer_argoverse
  - override /head: none

K: 6
B: 4
callbacks:
  early_stopping:
    min_delta: 0.005  # metres: its 3 s horizon has smaller errors than the 6 s of the nuScenes-like profile
