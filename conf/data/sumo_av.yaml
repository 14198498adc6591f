# SUMO traffic with Argoverse-like timing (10 Hz, T_h=16, T_f=30, R=5, stride 1); networks, demand and drivers as
# in sumo.yaml, only the timing and the window hop differ.
defaults:
  - sumo@_here_
  - _self_

name: sumo_av
dt: 0.1
history: 16
future: 30
steps: 5
stride: 1

# Crops as in sumo.yaml (window 16 + 4 + 1 + 30 = 51 steps, 5.1 s): ~15 agents and ~55 lane segments per step.

source:
  # Size: ~7,400 train / ~2,700 val rollouts in ~45 s on 2 cores (SUMO 1.28).
  hop: 200                  # steps (20 s) between one target's windows
