# LAformer, Argoverse preset (official README command: hidden 128, 3 laneGCN layers, lane loss weight 10, top-2 lanes
# per future step, second stage on). Schema: retrospect.models.laformer.LAformerConfig.
defaults:
  - /schema/model/laformer@_here_
  - _self_

_target_: retrospect.models.laformer.LAformer
num_modes: ${K}
future_len: ${data.future}
history_len: ${data.history}
hidden_dim: 128
fusion_layers: 3
fusion_heads: 8
lane_heads: 32
topk: 2
latent_dim: 2
dropout: 0.1
attention_dropout: 0.0  # official 0.1 (nn.TransformerDecoderLayer); 0 keeps the fused attention kernel
refine: true
lane_loss_weight: 10.0
offset_loss_weight: 5.0
heading_loss_weight: 2.0
memory: 0  # M > 0: attend to the target states of the last M rollout steps (models/memory.py)
