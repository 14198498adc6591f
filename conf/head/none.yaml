# Closed-loop baseline: no retrospection (equals open-loop training on rollout-structured data). Schema:
# retrospect.heads.none.NoHeadConfig (no head is built; the attention heads' options are taken and left unused).
defaults:
  - /schema/head/none@_here_
  - _self_
