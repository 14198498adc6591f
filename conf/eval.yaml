# `python -m retrospect.eval ckpt_path=...`: everything about the model comes from the checkpoint; the data
# config is composed here (default: the one the checkpoint was trained on, via its run dir) and can be overridden.
defaults:
  - /schema/eval_root@_here_
  - _self_
  - data: sumo
  - trainer: default
  - logger: tensorboard
  - paths: default
  - eval: default
  - hydra: default
  - optional local: default

task_name: eval
seed: 0
ckpt_path: ???
split: val
use_training_data_config: true  # take data.* from the checkpoint's run (.hydra/config.yaml) unless overridden
