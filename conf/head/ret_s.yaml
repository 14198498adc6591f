# Ret-S: self-attention over the B error tokens -> linear -> T_f x 2 offsets.
defaults:
  - /schema/head@_here_
  - _self_
name: ret_s
_target_: retrospect.heads.ret_s.RetS
