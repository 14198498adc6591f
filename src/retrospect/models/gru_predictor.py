"""A light map-free predictor: the target's history (plus, optionally, a pooled neighbour summary) -> GRU -> K
Laplace modes. Same outputs and loss style as LAformer (best-mode Laplace NLL + soft-target mode CE); it keeps tests
and smoke runs fast and serves as a lane-free baseline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from omegaconf import MISSING
from torch import nn

from retrospect.config.options import options_config
from retrospect.models.base import Prediction, Predictor, StepInputs
from retrospect.models.layers import (
    AGENT_POINT_DIM,
    MLP,
    ModeGRUDecoder,
    PolylineGRUEncoder,
    agent_point_features,
    check_inputs,
    init_weights,
    mlp_head,
)


@dataclass
class GRUPredictorConfig:
    """Schema of ``conf/model/gru.yaml`` (stored as ``schema/model/gru``)."""

    SCHEMA_NAME: ClassVar[str] = "gru"  # the module keeps the name checkpoints' _target_ imports it by
    _target_: str = "retrospect.models.gru_predictor.GRUPredictor"
    num_modes: int = MISSING  # K
    future_len: int = MISSING  # T_f
    history_len: int = MISSING  # T_h (the model sees T_h + 1 points)
    hidden_dim: int = 32
    encoder_layers: int = 1
    use_neighbours: bool = True  # add a masked max-pool over the neighbours' latest valid states


CONFIG = GRUPredictorConfig


class GRUPredictor(Predictor):
    """Map-free GRU predictor. ``Prediction.aux``: ``embedding`` (N, H) the fused target encoding."""

    Config = GRUPredictorConfig

    def __init__(self, config: GRUPredictorConfig | None = None, /, **options: Any) -> None:
        """From a ``GRUPredictorConfig`` or, as Hydra instantiates ``model``, from its fields."""
        super().__init__()
        cfg = self.config = options_config(GRUPredictorConfig, config, options, "model.")
        h, num_modes, use_neighbours = cfg.hidden_dim, cfg.num_modes, cfg.use_neighbours
        self.num_modes, self.future_len, self.history_len, self.hidden_dim = num_modes, cfg.future_len, cfg.history_len, h
        self.use_neighbours = use_neighbours
        self.target_encoder = PolylineGRUEncoder(AGENT_POINT_DIM, h, num_layers=cfg.encoder_layers, second_mlp=False)
        self.neighbour_encoder = MLP(AGENT_POINT_DIM + 1, h) if use_neighbours else None
        self.fuse = MLP(2 * h if use_neighbours else h, h)
        self.mode_proj = nn.Sequential(nn.Linear(h, num_modes * h), nn.LayerNorm(num_modes * h), nn.ReLU())
        self.pi = mlp_head(2 * h, h, 1)
        self.decoder = ModeGRUDecoder(h, cfg.future_len)
        self.apply(init_weights)

    def neighbour_summary(self, feat: torch.Tensor, inputs: StepInputs) -> torch.Tensor:
        """Max-pool over real neighbours (agents 1..A-1) of an MLP of their latest valid point and its age
        -> (N, H); zero for a sample without neighbours."""
        valid = inputs.agent_history_valid[:, 1:]  # (N, A-1, H)
        n, a, h_pts = valid.shape
        if a == 0:
            return feat.new_zeros(n, self.hidden_dim)
        steps = torch.arange(h_pts, device=valid.device)
        last = (valid * (steps + 1)).argmax(-1)  # latest valid index (0 when none; masked below)
        point = feat[:, 1:].gather(2, last[..., None, None].expand(n, a, 1, feat.shape[-1]))[:, :, 0]
        age = ((h_pts - 1 - last).to(feat.dtype) / max(h_pts - 1, 1))[..., None]
        e = self.neighbour_encoder(torch.cat([point, age], dim=-1))  # (N, A-1, H)
        real = inputs.agent_mask[:, 1:] & valid.any(-1)
        e = e.masked_fill(~real[..., None], float("-inf")).amax(1)
        return torch.where(real.any(-1, keepdim=True), e, torch.zeros_like(e))

    def forward(self, inputs: StepInputs) -> Prediction:
        check_inputs(inputs, self.history_len, "GRUPredictor.forward")
        feat = agent_point_features(inputs)  # (N, A, H_pts, C)
        enc = self.target_encoder(feat[:, 0])  # (N, H)
        if self.neighbour_encoder is not None:
            enc = self.fuse(torch.cat([enc, self.neighbour_summary(feat, inputs)], dim=-1))
        else:
            enc = self.fuse(enc)
        n, k, h = enc.shape[0], self.num_modes, self.hidden_dim
        modes = self.mode_proj(enc).view(n, k, h)
        logits = self.pi(torch.cat([enc[:, None].expand(n, k, h), modes], dim=-1)).squeeze(-1)
        _, loc, scale = self.decoder(modes, enc)
        return Prediction(loc=loc, scale=scale, logits=logits, aux={"embedding": enc})
