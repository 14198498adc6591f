# Ret-S: self-attention over the B error tokens -> linear -> T_f x 2 offsets.
# Everything is declared once, in the schema (retrospect.heads.ret_s.RetSConfig: dim 64, num_heads 4, num_layers 1,
# dropout 0; override as head.dim=128); the system adds T_f, from its predictor, and B.
defaults:
  - /schema/head/ret_s@_here_
  - _self_
