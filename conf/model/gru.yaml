# Light map-free GRU predictor (target history + pooled neighbours -> GRU -> K Laplace modes); fast smoke runs and a
# lane-free baseline. Schema: retrospect.models.gru_predictor.GRUPredictorConfig.
defaults:
  - /schema/model/gru@_here_
  - _self_

_target_: retrospect.models.gru_predictor.GRUPredictor
num_modes: ${K}
future_len: ${data.future}
history_len: ${data.history}
hidden_dim: 32
encoder_layers: 1
use_neighbours: true
