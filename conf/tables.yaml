# `python -m retrospect.tables` (make reproduce-tables): the paper's experiments on the embedded data, as Hydra
# multiruns of retrospect.train (+ retrospect.eval for the OOD studies), then Markdown tables from their metrics.json.
# Each sweep writes <out_dir>/<name>/<override_dirname>/; names starting with "buffer" are buffer-length ablations
# (their B=6 entry comes from the matching "main" sweep), names starting with "ood" are evaluations (see `ood`).
defaults:
  - /schema/tables@_here_
  - paths: default
  - _self_

stage: all  # run | collect | all
out_dir: ${paths.root}/outputs/tables
experiments: [main, ood, blank, main_gru, buffer_gru, ood_gru, blank_gru, interaction]  # also: buffer, argoverse
overrides: []  # appended to every training run, e.g. ["trainer.max_epochs=2", "data.limit_train=200"]
sweeps:
  main: ["experiment=sumo_main", "head=none,ret_s,ret_c"]  # LAformer, K=5, B=6 (paper Table I / Fig. 1)
  buffer: ["experiment=sumo_main", "head=ret_s,ret_c", "B=1,2,4"]  # paper Table III (with LAformer)
  main_gru: ["experiment=sumo_gru", "head=none,ret_s,ret_c"]
  buffer_gru: ["experiment=sumo_gru", "head=ret_s,ret_c", "B=1,2,4"]  # the cheap buffer ablation (B=6: main_gru)
  interaction: ["experiment=interaction_main", "head=none,ret_c"]  # real data
  argoverse: ["experiment=sumo_av_main", "head=none,ret_s,ret_c"]
  control: ["experiment=sumo_main", "head=ret_c", "system.head_trains_predictor=false"]  # paper Table II setting (10 Hz, R=5, K=6)
ood:  # evaluation name -> the sweep whose checkpoints it evaluates with agent dropout (paper Fig. 4)
  ood: main
  ood_gru: main_gru
agent_dropout: 0.1
blank:  # diagnostic: the same checkpoints with the buffer hidden at every step (what is left is refinement)
  blank: main
  blank_gru: main_gru
  blank_control: control
hydra:
  run:
    dir: ${out_dir}/.hydra_tables/${now:%Y-%m-%d_%H-%M-%S}
