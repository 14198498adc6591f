# The schedule of experiment=sumo_av_main (6 epochs): StepLR, the learning rate times 0.3 after 3 epochs. A group
# option of its own, so that scheduler=<another> replaces it whole.
defaults:
  - step
  - _self_

step_size: 3
