# The README's numbers: every experiment at its recipe's budget, three training seeds for the main table.
# Hours on 2 cores: run it in the background; a rerun skips finished runs and resumes interrupted ones.
name: full
caption: "Profile `full`: every recipe at its own budget (conf/experiment/), except the latent-memory sweeps: all four variants of a data set at one fixed budget (SUMO: the first 3,000 training scenarios, 2 epochs; INTERACTION: all training windows, 2 epochs; SUMO warm-started from the baseline's epoch-9 checkpoint: 2,000 scenarios, 2 epochs), the same for each."
seeds: [0, 1, 2]
cores: 2  # independent chains (SUMO, Argoverse-like, INTERACTION) train side by side; a baseline takes both (threads: 2)
# The order is the priority (after the seed): what waits on a converged baseline soonest first, long one-stage
# trainings last, since a run directory may not outlive the session that trains it.
experiments: [physics, converge, main, blank, ood, ood_nearest, ood_all, ood_leader, budget, blank_budget, buffer, head_seed, physics_retro, blank_physics_retro,
              physics_dense, converge_dense, dense, ood_dense, ood_leader_dense, ood_all_dense, physics_av, converge_av, argoverse, blank_av,
              physics_nuscenes, physics_retro_nuscenes, blank_nuscenes, physics_interaction, physics_retro_interaction, blank_physics_interaction, converge_interaction, interaction, blank_interaction, ood_interaction,
              ood_leader_interaction, ood_all_interaction, one_stage, blank_one_stage,
              memory, blank_memory, memory_warm, blank_memory_warm, memory_interaction, blank_memory_interaction,
              converge_av_plateau, argoverse_plateau, blank_av_plateau]
common: []
overrides:
  # Four one-stage trainings per data set: a fixed budget, the same for all four, so the comparison fits a session.
  memory: ["trainer.max_epochs=2", "data.limit_train=3000"]
  memory_warm: ["data.limit_train=2000"]  # 2 epochs (the experiment's) from the converge run's epoch-9 checkpoint
  memory_interaction: ["trainer.max_epochs=2"]
  # The plateau recipe's Argoverse-like baseline needs ~18 epochs (~7.5 h here): three such runs, and a cosine over 8
  # epochs, were lost with their machines (docs/FULL_PROFILE_LOG.md), which now last as little as one session. A
  # cosine over 4 epochs (~1 h 45 min) and its heads fit one session: a budget-limited baseline, said in the README.
  converge_av: ["scheduler=cosine", "trainer.max_epochs=4"]  # converge_av_plateau is the recipe as written
sweeps:
  # Run on seed 2, whose converged checkpoints were on the machine of sessions 17-20 (seed 0's were gone): the profile
  # re-makes what is on record instead of re-training seed 0's baseline for tables the README does not show.
  buffer: {seeds: [2]}
  head_seed: {seeds: [2]}
  memory_warm: {seeds: [2]}  # its blank_memory_warm evaluates the runs it has
