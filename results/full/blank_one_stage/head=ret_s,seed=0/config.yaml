task_name: eval
seed: 0
ckpt_path: /work/persist/tables/full/one_stage/head=ret_s,seed=0/checkpoints/epoch017.ckpt
split: val
use_training_data_config: true
K: 5
model: null
eval:
  agent_dropout: 0.0
  agent_dropout_seed: 0
  agent_dropout_select: random
  blank_buffer: true
paths:
  root: ${oc.env:PROJECT_ROOT,${project_root:}}
  cache_dir: ${oc.env:RETROSPECT_CACHE,${paths.root}/.cache/retrospect}
  shared_data: ${oc.env:RETROSPECT_SHARED_DATA,${paths.root}/../shared/data}
  output_dir: ${hydra:runtime.output_dir}
data:
  history: 4
  future: 12
  steps: 7
  stride: 1
  agent_radius: 80.0
  max_agents: 32
  lane_radius: 40.0
  max_lanes: 80
  lane_points: 5
  lane_spacing: 2.0
  agent_dropout: 0.0
  agent_dropout_seed: 0
  agent_dropout_select: random
  _target_: retrospect.data.datamodule.RolloutDataModule
  name: sumo
  dt: 0.5
  batch_size: 32
  eval_batch_size: 64
  num_workers: 0
  pin_memory: false
  cache_dir: ${paths.cache_dir}
  seed: 0
  limit_train: null
  limit_val: null
  source:
    _target_: retrospect.data.sources.sumo.source.SumoSource
    dt: ${..dt}
    train_networks: 32
    val_networks: 10
    duration: 40.0
    warmup: 60.0
    layouts:
    - grid
    - spider
    - random
    junction_types:
    - traffic_light
    - priority
    - right_before_left
    lane_numbers:
    - 1
    - 3
    edge_length:
    - 100.0
    - 220.0
    speed_limit:
    - 11.1
    - 16.7
    network_size:
    - 3
    - 4
    random_lane_fraction: 0.5
    insertion_density:
    - 400.0
    - 800.0
    fringe_factor: 5.0
    min_trip_distance: 250.0
    num_driver_types: 60
    car_follow_models:
    - IDM
    - IDM
    - Krauss
    speed_factor:
    - 0.7
    - 1.3
    accel:
    - 1.0
    - 4.0
    decel:
    - 2.5
    - 6.0
    tau:
    - 0.6
    - 2.5
    sigma:
    - 0.0
    - 0.6
    min_gap:
    - 1.5
    - 3.5
    lc_speed_gain:
    - 0.2
    - 5.0
    lc_assertive:
    - 0.5
    - 3.0
    vehicle_length:
    - 3.8
    - 5.4
    vehicle_width:
    - 1.65
    - 2.0
    step_length: 0.1
    lanechange_duration: 3.0
    time_to_teleport: 120.0
    hop: 46
    min_target_displacement: 2.0
    max_speed: 60.0
    num_workers: 2
    sumo_home: null
    work_dir: null
    progress: true
trainer:
  _target_: lightning.pytorch.Trainer
  default_root_dir: ${paths.output_dir}
  max_epochs: 12
  accelerator: cpu
  devices: 1
  gradient_clip_val: 5.0
  log_every_n_steps: 10
  check_val_every_n_epoch: 1
  deterministic: false
  enable_progress_bar: true
  num_sanity_val_steps: 0
logger:
  tensorboard:
    _target_: lightning.pytorch.loggers.TensorBoardLogger
    save_dir: ${paths.output_dir}
    name: tensorboard
    version: ''
    default_hp_metric: false
  csv:
    _target_: lightning.pytorch.loggers.CSVLogger
    save_dir: ${paths.output_dir}
    name: csv
    version: ''
