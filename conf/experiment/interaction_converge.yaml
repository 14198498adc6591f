# @package _global_
# Converged baseline on INTERACTION: every shared location (train/val split by recording), one window every 20 s
# along each moving vehicle's track (data=interaction_cpu), LAformer nuScenes preset with K=6, trained until validation stops improving.
defaults:
  - converge
  - override /data: interaction_cpu
  - override /model: laformer_nuscenes
  - override /head: none

K: 6
B: 6
callbacks:
  early_stopping:
    min_delta: 0.005  # metres: ~1 % of its minADE (~0.45 m after 2 epochs; SUMO is ~0.84 m converged)
