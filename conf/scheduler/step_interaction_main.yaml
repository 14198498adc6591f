# The schedule of experiment=interaction_main (3 epochs): StepLR, the learning rate times 0.3 after 2 epochs. A group
# option of its own, so that scheduler=<another> replaces it whole.
defaults:
  - step
  - _self_

step_size: 2
