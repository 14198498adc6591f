# The README's numbers: every experiment at its recipe's budget, three training seeds for the main table.
# Hours on 2 cores: run it in the background; a rerun skips finished runs and resumes interrupted ones.
name: full
caption: "Profile `full`: every recipe at its own budget (conf/experiment/)."
seeds: [0, 1, 2]
experiments: [physics, converge, main, blank, budget, buffer, one_stage, physics_retro, ood, ood_nearest, ood_all, ood_leader,
              converge_dense, dense, ood_dense, ood_leader_dense, physics_av, converge_av, argoverse, blank_av, physics_interaction, converge_interaction, interaction,
              blank_interaction, memory, blank_memory, memory_interaction, blank_memory_interaction]
common: []
overrides: {}
