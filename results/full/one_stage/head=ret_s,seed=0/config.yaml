task_name: train
seed: 0
head_seed: null
K: 5
B: 6
ckpt_path: null
resume: true
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 0.001
  weight_decay: 0.0
scheduler:
  _target_: torch.optim.lr_scheduler.ReduceLROnPlateau
  _partial_: true
  mode: min
  factor: 0.3
  patience: 0
  threshold: 0.01
  threshold_mode: rel
  min_lr: 1.0e-05
metrics:
  min_criterion: ADE
  miss_criterion: FDE
  miss_threshold: 2.0
system:
  head_loss_weight: 1.0
  head_trains_predictor: true
  predictor_checkpoint: null
  freeze_predictor: false
  figure_every_n_epochs: 3
  buffer:
    store: most_likely
    detach: true
eval:
  agent_dropout: 0.0
  agent_dropout_seed: 0
  agent_dropout_select: random
  blank_buffer: false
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
model:
  _target_: retrospect.models.laformer.LAformer
  num_modes: ${K}
  future_len: ${data.future}
  history_len: ${data.history}
  hidden_dim: 64
  fusion_layers: 1
  fusion_heads: 8
  lane_heads: 32
  topk: 2
  latent_dim: 2
  dropout: 0.1
  attention_dropout: 0.0
  refine: true
  lane_loss_weight: 0.9
  offset_loss_weight: 5.0
  heading_loss_weight: 2.0
  memory: 0
head:
  _target_: retrospect.heads.ret_s.RetS
  _partial_: true
  name: ret_s
  dim: 64
  num_heads: 4
  num_layers: 1
  dropout: 0.0
trainer:
  _target_: lightning.pytorch.Trainer
  default_root_dir: ${paths.output_dir}
  max_epochs: 40
  accelerator: cpu
  devices: 1
  gradient_clip_val: 5.0
  log_every_n_steps: 10
  check_val_every_n_epoch: 1
  deterministic: false
  enable_progress_bar: false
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
callbacks:
  model_checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    filename: epoch{epoch:03d}
    monitor: val/minADE
    mode: min
    save_top_k: 1
    auto_insert_metric_name: false
  last_checkpoint:
    _target_: retrospect.callbacks.last_checkpoint.LastCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
  learning_rate_monitor:
    _target_: lightning.pytorch.callbacks.LearningRateMonitor
    logging_interval: epoch
  progress_bar:
    _target_: lightning.pytorch.callbacks.TQDMProgressBar
    refresh_rate: 20
  model_summary:
    _target_: lightning.pytorch.callbacks.RichModelSummary
    max_depth: 2
  rng_state:
    _target_: retrospect.callbacks.rng_state.RngStateCheckpoint
  plateau_resume:
    _target_: retrospect.callbacks.plateau_resume.PlateauStepOnResume
  rollout_steps_layout:
    _target_: retrospect.callbacks.custom_scalars.RolloutStepsLayout
  early_stopping:
    _target_: lightning.pytorch.callbacks.EarlyStopping
    monitor: val/minADE
    mode: min
    min_delta: 0.01
    patience: 3
  ladder:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints/ladder
    filename: epoch{epoch:03d}
    every_n_epochs: 1
    save_top_k: -1
    auto_insert_metric_name: false
