# The paper's budgets, for a GPU: converge with a larger patience and up to 100 epochs, heads 50 epochs, 3 seeds.
name: paper
caption: "Profile `paper`: the paper's budgets on a GPU (trainer.accelerator=auto)."
seeds: [0, 1, 2]
experiments: [physics, converge, main, blank, budget, blank_budget, buffer, head_seed, one_stage, blank_one_stage, physics_retro, blank_physics_retro, ood, ood_nearest, ood_all, ood_leader,
              physics_dense, converge_dense, dense, ood_dense, ood_leader_dense, ood_all_dense, physics_av, converge_av, argoverse, blank_av, physics_nuscenes, physics_retro_nuscenes, blank_nuscenes, physics_interaction, physics_retro_interaction, blank_physics_interaction, converge_interaction, interaction,
              blank_interaction, ood_interaction, ood_leader_interaction, ood_all_interaction,
              memory, blank_memory, memory_warm, blank_memory_warm, memory_interaction, blank_memory_interaction]
common: ["trainer.accelerator=auto", "data.num_workers=4"]
overrides:
  converge: ["trainer.max_epochs=100", "callbacks.early_stopping.patience=6"]
  converge_av: ["trainer.max_epochs=100", "callbacks.early_stopping.patience=6"]
  converge_interaction: ["trainer.max_epochs=100", "callbacks.early_stopping.patience=6"]
  one_stage: ["trainer.max_epochs=100", "callbacks.early_stopping.patience=6"]
  main: ["trainer.max_epochs=50"]
  budget: ["trainer.max_epochs=50"]
  buffer: ["trainer.max_epochs=50"]
  head_seed: ${.main}  # the runs it is compared with: the same budget
  argoverse: ["trainer.max_epochs=50"]
  interaction: ["trainer.max_epochs=50"]
  memory: ["trainer.max_epochs=100", "callbacks.early_stopping.patience=6"]
  memory_interaction: ["trainer.max_epochs=100", "callbacks.early_stopping.patience=6"]
