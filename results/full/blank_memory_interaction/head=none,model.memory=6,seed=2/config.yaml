task_name: eval
seed: 2
ckpt_path: /work/persist/tables/full/memory_interaction/head=none,model.memory=6,seed=2/checkpoints/epoch001.ckpt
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
    hop: 10
    locations: null
    files: null
    limit_files: null
    val_list: null
    val_fraction: 0.2
    split_seed: 0
    include_pedestrians: true
    min_target_displacement: 0.0
    require_map: true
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
