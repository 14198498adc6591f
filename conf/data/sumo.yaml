# Embedded default: SUMO traffic generated locally, nuScenes-like timing (2 Hz, T_h=4, T_f=12, R=7, stride 1).
defaults:
  - /schema/data@_here_
  - /schema/source/sumo@source
  - _self_

name: sumo
dt: 0.5
history: 4
future: 12
steps: 7
stride: 1
cache_dir: ${paths.cache_dir}
seed: ${seed}

source:
  _target_: retrospect.data.sources.sumo.source.SumoSource
  # (the SUMO helper fills in the generator settings)
