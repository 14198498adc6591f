# `python -m retrospect.data data=<name> [plot=rollout.png] [plot_index=0] [rebuild=true] [drivers=drivers.csv]`
defaults:
  - /schema/data_cli@_here_
  - _self_
  - data: sumo
  - paths: default
  - hydra: default
  - optional local: default

task_name: data
seed: 0
plot: null  # write a PNG of one scenario's rollout steps here
plot_index: 0  # which validation scenario to draw
rebuild: false  # ignore an existing cache
drivers: null  # write the hidden driver of each validation sample's target here (CSV; SUMO data only)
