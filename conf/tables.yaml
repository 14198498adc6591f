# `python -m retrospect.tables [profile=quick|full|paper]` (make reproduce-tables PROFILE=...): the experiments on
# the embedded data, as jobs of retrospect.train / retrospect.eval, then tables and figures from their metrics.json.
# A sweep (src/retrospect/tables/plan.py has the details):
#   train: [overrides] | eval: [overrides]   the grid (comma values are swept); a list of lists is several grids
#   of: <sweep>      train: the frozen predictor is that sweep's head=none run of the same seed (two stages);
#                    eval: evaluate every finished run of that sweep (a list: of those sweeps)
#   heads_only: true eval: only the runs with a retrospection head (hiding a baseline's buffer changes nothing)
#   rungs: [epochs]  with of: the predictor after each of these epochs (the baseline's checkpoints/ladder/)
#   from_epoch: N    with of: every job starts from the predictor after N epochs (frozen or warm start: the experiment says)
#   seeds: all       every seed of the profile; a list: those of the profile's it names (default: its first only)
#   threads: N       torch threads per training job (default 1): fixed here, since a CPU training's numbers depend on it
#   drivers: [data overrides]  the hidden driver of each validation target (SUMO), written by the data command into
#                    the sweep's results: a budget table is followed by what its gain follows among the driver traits
#   repeats: true    a main table is followed by whether each head's gain repeats in an agent's next window
#   same_predictor: <sweep>  ... and by whether it repeats in that sweep's run of the same seed and head (a head
#                    trained again with another head_seed on the same frozen predictor)
#   against: <sweep> ... and by each head's paired difference to the same head and seed of that sweep (one stage
#                    against two stages)
#   bootstrap: track its intervals resample whole tracks (all their windows together), not rollouts: for data
#                    whose windows of one track overlap (default: scenario)
#   table: main | curve | budget | buffer | physics; title; baseline_from: sweeps whose head=none runs a table
#   without its own baseline compares with; reference: the in-distribution sweeps of an OOD table
# The profile (conf/profile/) picks the experiments, seeds and budgets; runs go to out_dir (not tracked), their
# small files to results_dir (tracked: the tables rebuild from it with stage=collect on a fresh clone).
defaults:
  - /schema/tables@_here_
  - paths: default
  - profile: full
  - _self_

stage: all  # run | collect | all | status (per sweep and seed: jobs done, to run, or what it waits for; runs nothing)
out_dir: ${paths.root}/outputs/tables/${profile.name}
results_dir: ${paths.root}/results/${profile.name}
cores: ${profile.cores}  # the cores the jobs share: a job starts once its sweep's threads (default 1) are free

sweeps:
  # ---- SUMO, nuScenes-like (2 Hz, R=7, K=5), LAformer nuScenes preset (paper Table I) ----
  physics:
    eval: [["model=constant_velocity", "K=1"], ["model=physics_fan", "K=5"]]
    table: physics
    title: "Physics references on the SUMO validation set (nothing trained)"
  converge:
    threads: 2  # the chain waits for it: both cores (its numbers are those of 2 threads)
    train: ["experiment=sumo_converge"]
    seeds: all
    table: curve
    title: "The converged closed-loop baseline: validation minADE by epoch until EarlyStopping (experiment=sumo_converge)"
  main:
    train: ["experiment=sumo_retro", "head=ret_s,ret_c"]
    of: converge
    seeds: all
    baseline_from: converge
    title: "SUMO (nuScenes-like: 2 Hz, R=7, K=5), LAformer converged, then each head on its frozen predictor"
  blank:
    eval: ["eval.blank_buffer=true"]
    of: main
    baseline_from: converge
    title: "Diagnostic: the main checkpoints with the error buffer hidden at every step (what is left is refinement)"
  budget:
    train: ["experiment=sumo_retro", "head=ret_s,ret_c"]
    of: converge
    rungs: [1, 2, 4, 8]
    baseline_from: [converge, main]
    table: budget
    drivers: ["data=sumo"]  # what the gain follows: the validation targets' hidden drivers (tables/drivers.py)
    title: "The retrospection gain against the base predictor's training budget (SUMO, seed 0)"
  blank_budget:
    eval: ["eval.blank_buffer=true"]
    of: budget
    heads_only: true
    table: budget  # with the buffer-hidden runs: each head with and without its buffer, rung by rung
    baseline_from: [budget, converge, main, blank]  # the rungs' baselines and heads; the converged rung from main/blank
    title: "Diagnostic: the budget heads with the error buffer hidden (what is left is refinement of the frozen predictor)"
  buffer:
    train: ["experiment=sumo_retro", "head=ret_s,ret_c", "B=1,2,4"]
    of: converge
    baseline_from: [main, converge]
    table: buffer
    title: "Buffer length ablation (paper Table III): Ret-S and Ret-C on the converged frozen predictor, final-step minADE"
  head_seed:  # the low cross-seed ρ of the gain: the head's training noise, or each predictor's own errors?
    train: ["experiment=sumo_retro", "head=ret_s,ret_c", "head_seed=1000"]
    of: converge
    baseline_from: converge
    same_predictor: main
    title: "SUMO, each head trained again with another seed (head_seed=1000) on the same frozen predictor"
  one_stage:
    threads: 2  # a baseline's budget: within one session only with both cores
    train: ["experiment=sumo_converge", "head=ret_s,ret_c"]
    baseline_from: converge
    against: main  # the same head trained in two stages on the converged predictor of the same seed
    title: "One stage at the converged budget: LAformer and head trained together from scratch (experiment=sumo_converge)"
  blank_one_stage:
    eval: ["eval.blank_buffer=true"]
    of: one_stage
    heads_only: true
    baseline_from: converge
    against: one_stage  # the same model with its buffer shown: what the buffer adds
    title: "Diagnostic: the one-stage heads with the error buffer hidden (what the buffer adds inside a jointly trained model)"
  physics_retro:
    train: ["experiment=sumo_retro", "model=physics_fan", "head=ret_s,ret_c"]
    baseline_from: physics
    title: "Retrospection on top of the physics fan (nothing but the head trains)"
  blank_physics_retro:
    eval: ["eval.blank_buffer=true"]
    of: physics_retro
    baseline_from: physics
    title: "Diagnostic: the heads on the physics fan with the error buffer hidden (what is left is refinement)"
  ood:
    eval: ["eval=ood"]
    of: [converge, main]
    reference: [converge, main]
    title: "Out-of-distribution (paper Fig. 4): a random 10 % of the non-target agents missed in every step"
  ood_nearest:
    eval: ["eval=ood_nearest"]
    of: [converge, main]
    reference: [converge, main]
    title: "Out-of-distribution: the 10 % of the non-target agents closest to the target missed in every step"
  ood_all:
    eval: ["eval.agent_dropout=1.0"]
    of: [converge, main]
    reference: [converge, main]
    title: "Out-of-distribution, extreme: every non-target agent missed in every step"
  ood_leader:
    eval: ["eval=ood_leader"]
    of: [converge, main]
    reference: [converge, main]
    title: "Diagnostic: every agent that leads the target at some frame missed in every step (how much the leader is used)"
  # ---- SUMO with dense single-lane car-following (data=sumo_dense): where the leader matters ----
  physics_dense:
    eval: [["data=sumo_dense", "model=constant_velocity", "K=1"], ["data=sumo_dense", "model=physics_fan", "K=5"]]
    table: physics
    title: "Physics references on the dense single-lane SUMO validation set"
  converge_dense:
    threads: 2  # the chain waits for it: both cores (its numbers are those of 2 threads)
    train: ["experiment=sumo_converge", "data=sumo_dense"]
    table: curve
    title: "Converged baseline on dense single-lane SUMO traffic (data=sumo_dense)"
  dense:
    train: ["experiment=sumo_retro", "data=sumo_dense", "head=ret_s,ret_c"]
    of: converge_dense
    baseline_from: converge_dense
    title: "Dense single-lane SUMO traffic (data=sumo_dense), LAformer converged, two stages"
  ood_dense:
    eval: ["eval=ood"]
    of: [converge_dense, dense]
    reference: [converge_dense, dense]
    title: "Out-of-distribution on dense traffic: a random 10 % of the non-target agents missed in every step"
  ood_leader_dense:
    eval: ["eval=ood_leader"]
    of: [converge_dense, dense]
    reference: [converge_dense, dense]
    title: "Out-of-distribution on dense traffic: the target's leaders missed in every step"
  ood_all_dense:  # how much the dense predictor uses its neighbours at all
    eval: ["eval.agent_dropout=1.0"]
    of: [converge_dense, dense]
    reference: [converge_dense, dense]
    title: "Out-of-distribution on dense traffic, extreme: every non-target agent missed in every step"
  # ---- SUMO, Argoverse-like (10 Hz, 1.6 s history, 3 s future, R=5, K=6), LAformer Argoverse preset (Table II) ----
  physics_av:
    eval: [["data=sumo_av", "model=constant_velocity", "K=1"], ["data=sumo_av", "model=physics_fan", "K=6"]]
    table: physics
    title: "Physics references on the Argoverse-like SUMO validation set"
  converge_av:
    threads: 2  # the chain waits for it: both cores (its numbers are those of 2 threads)
    train: ["experiment=sumo_av_converge"]
    table: curve
    title: "Baseline, Argoverse-like SUMO profile: validation minADE by epoch (experiment=sumo_av_converge)"
  argoverse:
    train: ["experiment=sumo_av_retro", "head=ret_s,ret_c"]
    of: converge_av
    baseline_from: converge_av
    title: "SUMO Argoverse-like profile (10 Hz, R=5, K=6), LAformer Argoverse preset, two stages"
  blank_av:
    eval: ["eval.blank_buffer=true"]
    of: argoverse
    baseline_from: converge_av
    against: argoverse  # the same heads with the buffer shown: what the buffer adds
    title: "Diagnostic: the Argoverse-like heads with the buffer hidden"
  # The same chain on the baseline trained to its plateau as the recipe is written (~18 epochs, 6-7.5 h on 2 cores),
  # where the full profile's converge_av is budget-limited: a run that outlives its machine, so a separate sweep.
  converge_av_plateau:
    threads: 2
    train: ["experiment=sumo_av_converge"]
    table: curve
    title: "Baseline, Argoverse-like SUMO profile, trained to its plateau: validation minADE by epoch (experiment=sumo_av_converge)"
  argoverse_plateau:
    train: ["experiment=sumo_av_retro", "head=ret_s,ret_c"]
    of: converge_av_plateau
    baseline_from: converge_av_plateau
    title: "SUMO Argoverse-like profile (10 Hz, R=5, K=6), LAformer Argoverse preset trained to its plateau, two stages"
  blank_av_plateau:
    eval: ["eval.blank_buffer=true"]
    of: argoverse_plateau
    baseline_from: converge_av_plateau
    against: argoverse_plateau
    title: "Diagnostic: the heads on the Argoverse-like baseline trained to its plateau, with the buffer hidden"
  # ---- real nuScenes: the v1.0-mini scenes of the shared data (data=scenarionet, official mini split) ----
  physics_nuscenes:
    eval: [["data=scenarionet", "model=constant_velocity", "K=1"], ["data=scenarionet", "model=constant_velocity_heading", "K=1"],
           ["data=scenarionet", "model=physics_fan", "K=5"], ["data=scenarionet", "model=physics_oracle", "K=1"]]
    table: physics
    title: "Physics references on real nuScenes (v1.0-mini, its 2 mini_val scenes): constant velocity, the devkit's ConstantVelocityHeading and PhysicsOracle (an upper bound: it picks by the ground truth), the fan"
  physics_retro_nuscenes:
    train: ["experiment=nuscenes_mini_retro", "head=ret_s,ret_c"]
    baseline_from: physics_nuscenes
    bootstrap: track  # a window at every sample (hop 1): 649 overlapping windows of 67 tracks
    title: "Real nuScenes (v1.0-mini): retrospection on top of the physics fan, trained on the 8 mini_train scenes"
  blank_nuscenes:
    eval: ["eval.blank_buffer=true"]
    of: physics_retro_nuscenes
    baseline_from: physics_nuscenes
    bootstrap: track
    title: "Diagnostic: the nuScenes heads on the physics fan with the error buffer hidden (what is left is refinement)"
  # ---- INTERACTION (real drone recordings, 10 Hz, R=7 steps 0.5 s apart, K=6), all shared locations ----
  physics_interaction:
    eval: [["data=interaction_cpu", "model=constant_velocity", "K=1"], ["data=interaction_cpu", "model=physics_fan", "K=6"]]
    table: physics
    title: "Physics references on the INTERACTION validation recordings"
  physics_retro_interaction:  # real interactions: what the buffer corrects of a physics model there
    train: ["experiment=interaction_retro", "model=physics_fan", "head=ret_s,ret_c"]
    baseline_from: physics_interaction
    title: "INTERACTION: retrospection on top of the physics fan (nothing but the head trains)"
  blank_physics_interaction:
    eval: ["eval.blank_buffer=true"]
    of: physics_retro_interaction
    baseline_from: physics_interaction
    title: "Diagnostic: the heads on INTERACTION's physics fan with the error buffer hidden (what is left is refinement)"
  converge_interaction:
    threads: 2  # the chain waits for it: both cores (its numbers are those of 2 threads)
    train: ["experiment=interaction_converge"]
    table: curve
    title: "Converged baseline, INTERACTION (experiment=interaction_converge)"
  interaction:
    train: ["experiment=interaction_retro", "head=ret_s,ret_c"]
    of: converge_interaction
    baseline_from: converge_interaction
    repeats: true  # does a recorded driver's gain repeat in the driver's next window? (tables/drivers.py)
    title: "INTERACTION (real recordings, all shared locations, split by recording), LAformer, two stages"
  blank_interaction:
    eval: ["eval.blank_buffer=true"]
    of: interaction
    baseline_from: converge_interaction
    title: "Diagnostic: the INTERACTION heads with the buffer hidden"
  ood_interaction:  # real interactions: does missing a tenth of the neighbours bite where agents negotiate?
    eval: ["eval=ood"]
    of: [converge_interaction, interaction]
    reference: [converge_interaction, interaction]
    title: "Out-of-distribution on INTERACTION: a random 10 % of the non-target agents missed in every step"
  ood_leader_interaction:
    eval: ["eval=ood_leader"]
    of: [converge_interaction, interaction]
    reference: [converge_interaction, interaction]
    title: "Out-of-distribution on INTERACTION: the target's leaders missed in every step"
  ood_all_interaction:  # how much the INTERACTION predictor uses its neighbours at all
    eval: ["eval.agent_dropout=1.0"]
    of: [converge_interaction, interaction]
    reference: [converge_interaction, interaction]
    title: "Out-of-distribution on INTERACTION, extreme: every non-target agent missed in every step"
  # ---- Latent memory (the paper's future work): LAformer model.memory=6 (the target states of its last 6 steps), ----
  # ---- alone and under Ret-C; memory trains with the predictor, so all four train in one stage, same recipe     ----
  memory:
    train: ["experiment=sumo_converge", "head=none,ret_c", "model.memory=0,6"]
    title: "SUMO, one stage: baseline, memory, Ret-C, Ret-C + memory (model.memory=6)"
  memory_warm:
    train: ["experiment=sumo_memory_warm", "head=none,ret_c", "model.memory=0,6"]
    of: converge
    from_epoch: 9
    title: "SUMO, on a trained predictor: all four start from the baseline after 9 epochs and fine-tune the same budget"
  blank_memory_warm:
    eval: ["eval.blank_buffer=true"]
    of: memory_warm
    title: "Diagnostic: the warm-started SUMO memory sweep with the error buffer hidden (memory stays)"
  blank_memory:
    eval: ["eval.blank_buffer=true"]
    of: memory
    title: "Diagnostic: the SUMO memory sweep with the error buffer hidden (memory stays)"
  memory_interaction:
    train: ["experiment=interaction_converge", "head=none,ret_c", "model.memory=0,6"]
    seeds: all  # memory + Ret-C gained most here: seeds say whether it holds
    title: "INTERACTION, one stage: baseline, memory, Ret-C, Ret-C + memory (model.memory=6)"
  blank_memory_interaction:
    eval: ["eval.blank_buffer=true"]
    of: memory_interaction
    baseline_from: memory_interaction  # seed 1's baseline: its blank evaluation is its own (no buffer to hide)
    title: "Diagnostic: the INTERACTION memory sweep with the error buffer hidden"
hydra:
  run:
    dir: ${out_dir}/.hydra_tables/${now:%Y-%m-%d_%H-%M-%S}
