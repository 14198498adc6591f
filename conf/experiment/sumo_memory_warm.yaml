# @package _global_
# Latent memory on a trained predictor (issue 11): every variant (head=none|ret_c, model.memory=0|6) starts from the
# same trained LAformer (system.predictor_checkpoint=<sumo_converge run>/checkpoints/ladder/epochNNN.ckpt), not
# frozen, and trains the same budget at a fine-tuning rate. A checkpoint without memory warm-starts a predictor with
# memory: the memory starts fresh with its output layer at zero, so all four start from the checkpoint's predictions.
#   python -m retrospect.train experiment=sumo_memory_warm model.memory=6 head=ret_c system.predictor_checkpoint=...
defaults:
  - sumo_converge

system:
  freeze_predictor: false
optimizer:
  lr: 3.0e-4
trainer:
  max_epochs: 2
