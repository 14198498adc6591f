# Ret-C: cross-attention from the current prediction's modes to the B error tokens -> T_f x 2 offsets per mode.
defaults:
  - /schema/head@_here_
  - _self_
name: ret_c
_target_: retrospect.heads.ret_c.RetC
