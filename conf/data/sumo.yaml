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
seed: 0  # data seed (what is generated or how splits are drawn), independent of the training seed

# Crops (window = 4 + 6 + 1 + 12 = 23 steps, 11.5 s): a typical sample has ~10-30 agents (mean ~17) and
# ~55 lane segments of 5 points per step (8 m each).
agent_radius: 80.0
max_agents: 32
lane_radius: 40.0
max_lanes: 80
lane_points: 5
lane_spacing: 2.0

source:
  _target_: retrospect.data.sources.sumo.source.SumoSource
  dt: ${..dt}               # fcd period = the data's time step
  # Size: ~7,500 train / ~2,600 val rollouts in ~50 s on 2 cores (SUMO 1.28).
  train_networks: 32
  val_networks: 10
  duration: 40.0            # s recorded per network
  warmup: 60.0              # s simulated first, so the network is full when recording starts
  hop: 46                   # steps between one target's windows (2 windows: samples of a vehicle >= 23 s apart)
  min_target_displacement: 2.0
  # Networks (drawn per network from these ranges).
  layouts: [grid, spider, random]
  junction_types: [traffic_light, priority, right_before_left]
  lane_numbers: [1, 3]
  edge_length: [100.0, 220.0]
  speed_limit: [11.1, 16.7]
  network_size: [3, 4]
  # Demand.
  insertion_density: [400.0, 800.0]   # vehicles / h / km of road
  # Hidden driver traits: 60 types per network, each trait uniform in its range.
  num_driver_types: 60
  car_follow_models: [IDM, IDM, Krauss]   # SUMO's IDM ignores sigma; Krauss drivers carry the imperfection
  speed_factor: [0.7, 1.3]
  accel: [1.0, 4.0]
  decel: [2.5, 6.0]
  tau: [0.6, 2.5]
  sigma: [0.0, 0.6]
  lc_speed_gain: [0.2, 5.0]
  lc_assertive: [0.5, 3.0]
  num_workers: 2
