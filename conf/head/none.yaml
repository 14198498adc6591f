# Closed-loop baseline: no retrospection (equals open-loop training on rollout-structured data).
defaults:
  - /schema/head@_here_
  - _self_
name: none
_target_: null
