# The whole pipeline in a few minutes, for the test suite (tests/test_tables_pipeline.py): the GRU predictor on a
# tiny SUMO generation, one or two epochs, one head, one rung; every table kind and figure is written.
name: smoke
caption: "Profile `smoke`: a pipeline check on a tiny generated data set; the numbers mean nothing."
seeds: [0]
experiments: [physics, converge, main, blank, budget, blank_budget, buffer, head_seed, ood]
common: ["data.source.train_networks=1", "data.source.val_networks=1", "data.source.duration=60",
         "data.source.warmup=30", "data.source.network_size=[3,3]", "data.source.num_workers=1",
         "data.source.progress=false", "data.limit_train=48", "data.limit_val=24", "logger=csv"]
overrides:
  converge: ["model=gru", "trainer.max_epochs=2"]
  main: ["model=gru", "trainer.max_epochs=1"]
  budget: ["model=gru", "trainer.max_epochs=1"]
  buffer: ["model=gru", "trainer.max_epochs=1"]
  head_seed: ${.main}  # the runs it is compared with: the same budget
sweeps:
  main: {train: ["experiment=sumo_retro", "head=ret_c"]}
  budget: {train: ["experiment=sumo_retro", "head=ret_c"], rungs: [1]}
  buffer: {train: ["experiment=sumo_retro", "head=ret_c", "B=2"]}
  head_seed: {train: ["experiment=sumo_retro", "head=ret_c", "head_seed=1000"]}
