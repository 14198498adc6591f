task_name: train
seed: 2
head_seed: null
K: 6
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
  history: 10
  future: 30
  steps: 7
  stride: 5
  agent_radius: 50.0
  max_agents: 32
  lane_radius: 50.0
  max_lanes: 80
  lane_points: 5
  lane_spacing: 2.0
  agent_dropout: 0.0
  agent_dropout_seed: 0
  agent_dropout_select: random
  _target_: retrospect.data.datamodule.RolloutDataModule
  name: interaction
  dt: 0.1
  batch_size: 32
  eval_batch_size: 64
  num_workers: 0
  pin_memory: false
  cache_dir: ${paths.cache_dir}
  seed: 0
  limit_train: null
  limit_val: null
  source:
    on_bad_input: error
    max_abs_coordinate: 1000000.0
    _target_: retrospect.data.sources.interaction.InteractionSource
    root: ${paths.shared_data}/interaction/recorded_trackfiles
    map_dir: ${paths.shared_data}/interaction/maps
    dt: ${..dt}
    hop: 200
    locations: null
    files: null
    limit_files: null
    val_list: null
    val_fraction: 0.2
    split_seed: 0
    include_pedestrians: true
    min_target_displacement: 1.0
    require_map: true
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
  _target_: null
  _partial_: true
  name: none
  dim: 64
  num_heads: 4
  num_layers: 1
  dropout: 0.0
trainer:
  _target_: lightning.pytorch.Trainer
  default_root_dir: ${paths.output_dir}
  max_epochs: 2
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
    min_delta: 0.005
    patience: 3
  ladder:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints/ladder
    filename: epoch{epoch:03d}
    every_n_epochs: 1
    save_top_k: -1
    auto_insert_metric_name: false
