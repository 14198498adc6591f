# Every table and figure of the full profile in <= 45 minutes on 2 cores, from a clean clone, set-up and data
# generation included (measured in README.md): small slices of the data, few epochs, one seed. The numbers show the pipeline works, not the method's gain (the caption of tables.md says so).
name: quick
caption: "Profile `quick`: small budgets (200 training and 200 validation scenarios; one to three epochs; one seed); these numbers check the pipeline, they do not measure the method."
seeds: [0]
cores: 2  # jobs of any sweeps whose sources are done share 2 cores (start-up and data loading weigh)
# The order is the priority (after the seed): what waits on a converged baseline soonest first, long one-stage
# trainings last, since a run directory may not outlive the session that trains it.
experiments: [physics, converge, main, blank, ood, ood_nearest, ood_all, ood_leader, budget, blank_budget, buffer, head_seed, physics_retro, blank_physics_retro,
              physics_dense, converge_dense, dense, ood_dense, ood_leader_dense, ood_all_dense, physics_av, converge_av, argoverse, blank_av,
              converge_av_plateau, argoverse_plateau, blank_av_plateau,
              physics_nuscenes, physics_retro_nuscenes, blank_nuscenes, physics_interaction, physics_retro_interaction, blank_physics_interaction, converge_interaction, interaction, blank_interaction, ood_interaction,
              ood_leader_interaction, ood_all_interaction, one_stage, blank_one_stage,
              memory, blank_memory, memory_warm, blank_memory_warm, memory_interaction, blank_memory_interaction]
common: ["data.limit_train=200", "data.limit_val=200"]
overrides:
  converge: ["trainer.max_epochs=3"]
  main: ["trainer.max_epochs=2"]
  budget: ["trainer.max_epochs=2"]
  buffer: ["trainer.max_epochs=2"]
  head_seed: ${.main}  # the runs it is compared with: the same budget
  one_stage: ["trainer.max_epochs=2"]
  physics_retro: ["trainer.max_epochs=2"]
  physics_retro_nuscenes: ["trainer.max_epochs=2"]
  physics_retro_interaction: ["trainer.max_epochs=2"]
  converge_dense: ["trainer.max_epochs=2"]
  dense: ["trainer.max_epochs=2"]
  converge_av: ["scheduler=cosine", "trainer.max_epochs=2"]  # as in the full profile, beside the plateau recipe
  argoverse: ["trainer.max_epochs=2"]
  converge_av_plateau: ["trainer.max_epochs=2"]
  argoverse_plateau: ["trainer.max_epochs=2"]
  converge_interaction: ["trainer.max_epochs=2"]
  interaction: ["trainer.max_epochs=2"]
  memory: ["trainer.max_epochs=1"]
  memory_interaction: ["trainer.max_epochs=1"]
  memory_warm: ["trainer.max_epochs=1"]
sweeps:
  memory_warm: {from_epoch: 2}  # the quick converge run trains 3 epochs
  # On these small slices a second thread barely speeds a baseline up (start-up and data loading weigh), and with
  # two the other chains wait for it: one thread each, so two chains train side by side.
  converge: {threads: 1}
  converge_dense: {threads: 1}
  converge_av: {threads: 1}
  converge_av_plateau: {threads: 1}
  converge_interaction: {threads: 1}
  one_stage: {threads: 1}
