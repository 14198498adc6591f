# @package _global_
# The recipe shared by the *_converge experiments: all training scenarios, Adam, the learning rate cut by 0.3
# whenever val/minADE stops improving by 1 % (ReduceLROnPlateau), stopped by EarlyStopping once 3 epochs in a row
# miss the best by 0.01 m (0.005 m where errors are smaller); every epoch's checkpoint is kept (callbacks=converge).
defaults:
  - override /scheduler: plateau
  - override /callbacks: converge

trainer:
  max_epochs: 40
optimizer:
  lr: 1.0e-3
