# @package _global_
# Stage 2 (experiment/two_stage.yaml) on real nuScenes: the ten v1.0-mini scenes of the shared data (data=scenarionet,
# the official mini split: 8 scenes, 1,314 training rollouts; mini_val, 649). Eight scenes cannot train LAformer, so
# the frozen predictor is the physics fan (nothing of it trains, no checkpoint) and only the head learns: does
# retrospection correct a physics model on real traffic? About 20 s per epoch on one thread.
#   python -m retrospect.train experiment=nuscenes_mini_retro head=ret_s
defaults:
  - two_stage
  - override /data: scenarionet
  - override /model: physics_fan
  - override /head: ret_c

K: 5
B: 6
