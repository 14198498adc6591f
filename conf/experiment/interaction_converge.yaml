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
    min_delta: 0.005  # metres: 0.01 m (SUMO's ~1 %) is ~5 % of the 0.215 m this baseline has after 14 epochs; this ~2 %
