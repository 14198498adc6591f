# Physics reference, K=1: exactly the nuScenes devkit's ConstantVelocityHeading (its speed the mean over the last
# 0.5 s, a backward difference; tests/test_physics.py checks it against the devkit). model=constant_velocity carries
# the speed to the latest point instead (second order), the better reference on SUMO. Nothing to train.
defaults:
  - constant_velocity@_here_
  - _self_

speed_estimate: backward
