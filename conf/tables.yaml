# `python -m retrospect.tables` (make reproduce-tables): the paper's experiments on the embedded data, as Hydra
# multiruns of retrospect.train (+ retrospect.eval for the OOD and diagnostic evaluations), then Markdown tables
# from their metrics.json. Each sweep writes <out_dir>/<into or its name>/<override_dirname>/; directories starting
# with "buffer" are buffer-length ablations (their B=6 entry comes from the matching "main" directory).
defaults:
  - /schema/tables@_here_
  - paths: default
  - _self_

stage: all  # run | collect | all
out_dir: ${paths.root}/outputs/tables
# (everything in the README's results; about 4 hours on 2 cores)
experiments: [main, main_heads, buffer, ood, ood_nearest, ood_all, blank, joint, blank_joint, main_gru, buffer_gru,
              ood_gru, blank_gru, interaction]
overrides: []  # appended to every training run, e.g. ["trainer.max_epochs=2", "data.limit_train=200"]
sweeps:
  # LAformer, K=5, B=6 (paper Table I / Fig. 1), two stages: the closed-loop baseline, then each head on its
  # frozen predictor, written next to it so one table compares the very same predictor with and without a head
  main: ["experiment=sumo_main", "head=none"]
  main_heads: {overrides: ["experiment=sumo_retro", "head=ret_s,ret_c"], predictor_from: main, into: main}
  buffer: {overrides: ["experiment=sumo_retro", "head=ret_c", "B=1,2,4"], predictor_from: main}  # Table III
  joint: ["experiment=sumo_main", "head=ret_s,ret_c"]  # one stage: predictor and head trained together
  control: ["experiment=sumo_main", "head=ret_c", "system.head_trains_predictor=false"]  # joint, head loss kept off the predictor
  main_gru: ["experiment=sumo_gru", "head=none,ret_s,ret_c"]
  buffer_gru: ["experiment=sumo_gru", "head=ret_s,ret_c", "B=1,2,4"]  # the cheap buffer ablation (B=6: main_gru)
  interaction: ["experiment=interaction_main", "head=none,ret_c"]  # real data
  argoverse: ["experiment=sumo_av_main", "head=none,ret_s,ret_c"]  # paper Table II setting (10 Hz, R=5, K=6)
evals:  # evaluation name -> [the sweep directory whose checkpoints it evaluates, retrospect.eval overrides...]
  ood: [main, "eval=ood"]  # paper Fig. 4: a random 10 % of the non-target agents missed in every step
  ood_nearest: [main, "eval=ood_nearest"]  # the 10 % closest to the target missed instead
  ood_all: [main, "eval.agent_dropout=1.0"]  # every non-target agent missed: the shift the SUMO predictor feels
  ood_gru: [main_gru, "eval=ood"]
  ood_nearest_gru: [main_gru, "eval=ood_nearest"]
  # diagnostic: the same checkpoints with the buffer hidden at every step (what is left is refinement)
  blank: [main, "eval.blank_buffer=true"]
  blank_gru: [main_gru, "eval.blank_buffer=true"]
  blank_joint: [joint, "eval.blank_buffer=true"]
  blank_control: [control, "eval.blank_buffer=true"]
hydra:
  run:
    dir: ${out_dir}/.hydra_tables/${now:%Y-%m-%d_%H-%M-%S}
