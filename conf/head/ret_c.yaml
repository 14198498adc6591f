# Ret-C: cross-attention from the current prediction's modes to the B error tokens -> T_f x 2 offsets per mode.
# Everything is declared once, in the schema (retrospect.heads.ret_c.RetCConfig: dim 64, num_heads 4, num_layers 1,
# dropout 0; override as head.dim=128); the system adds T_f, from its predictor.
defaults:
  - /schema/head/ret_c@_here_
  - _self_
