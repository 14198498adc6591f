# The schedule of experiment=two_stage (20 epochs): StepLR, the learning rate times 0.3 after 14 epochs. A group
# option of its own, so that scheduler=<another> replaces it whole.
defaults:
  - step
  - _self_

step_size: 14
