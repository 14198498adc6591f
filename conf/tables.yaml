# `python -m retrospect.tables` (make reproduce-tables): the paper's experiments on the embedded data, as Hydra
# multiruns of retrospect.train (+ retrospect.eval for the OOD study), then Markdown tables from their metrics.json.
defaults:
  - /schema/tables@_here_
  - paths: default
  - _self_

stage: all  # run | collect | all
out_dir: ${paths.root}/outputs/tables
experiments: [main, ood, buffer]  # also: argoverse (sumo_av, LAformer Argoverse preset, K=6)
overrides: []  # appended to every training run, e.g. ["trainer.max_epochs=2", "data.limit_train=200"]
sweeps:
  main: ["experiment=sumo_main", "head=none,ret_s,ret_c"]
  buffer: ["experiment=sumo_main", "head=ret_s,ret_c", "B=1,2,4"]  # B=6 comes from `main`
  argoverse: ["experiment=sumo_av_main", "head=none,ret_s,ret_c"]
ood:
  from: main  # evaluate these runs' best checkpoints
  agent_dropout: 0.1
hydra:
  run:
    dir: ${out_dir}/.hydra_tables/${now:%Y-%m-%d_%H-%M-%S}
