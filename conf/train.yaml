# Spine config of `python -m retrospect.train`. Order: schema, data, model, head, optimizer, scheduler, trainer, logger, callbacks,
# paths, eval, hydra, experiment, debug; _self_ right after the schema so experiments and debug presets override it.
defaults:
  - /schema/train@_here_
  - _self_
  - data: sumo
  - model: laformer_nuscenes
  - head: ret_c
  - optimizer: adam
  - scheduler: step
  - trainer: default
  - logger: tensorboard
  - callbacks: default
  - paths: default
  - eval: default
  - hydra: default
  - optional local: default
  - experiment: sumo_main  # the default run (`make train`); experiment=<name> picks another
  - debug: null

task_name: train
seed: 0
head_seed: null  # two stages only: seeds the head and the data order (seed still names the frozen predictor's run)
K: 5  # modes
B: 6  # error buffer length (rollout steps)
ckpt_path: null  # resume the whole training state from this checkpoint ("last" = this run dir's last.ckpt)
