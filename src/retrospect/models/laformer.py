"""LAformer (Liu et al., CVPR 2024) as its official code builds it, vectorised over samples, agents and lanes.

Pipeline (official module names in brackets):
  1. polyline encoders: agents and lanes, MLP then a 2-layer GRU, last hidden state [PointLevelSubGraph(_lane)];
  2. agent-lane fusion: lanes attend to agents, then agents to lanes, with residual adds [laneGCN_A2L / L2A];
  3. global interaction graph over all agent and lane tokens [GlobalGraphRes];
  4. dense lane-aware estimation: per future step a log-softmax over lanes, its top-k lanes become tokens the
     target attends to [GRUDecoder.dense_lane_aware];
  5. Laplace mixture decoder: K mode embeddings, mode logits, a GRU over T_f steps, loc/scale [GRUDecoder];
  6. second-stage refinement: stage-1 trajectory + observed past re-encoded, an offset per step
     [trajectory_refinement].

Deviations from the official code, on purpose:
  * The latent ``z ~ N(0, I)`` the official decoder resamples on *every* forward (eval included) is sampled only
    in training; at eval it is zero (its mean), so evaluation is deterministic. ``latent_dim=0`` removes it.
  * Padded agents and lanes are masked everywhere (the official global graph and lane softmax include padding).
  * A data set without lanes works (no lane tokens, the lane loss is skipped); the official code asserts lanes.
  * The dense lane label is computed in the loss from the ground truth and the lane polylines (nearest segment,
    point-to-polyline distance), not in preprocessing.
  * Dropout on the attention weights is a separate ``attention_dropout`` (default 0; the official layers use 0.1
    there as everywhere): with it the fused CPU attention kernel cannot be used. Set 0.1 for the official setting.
  * The never-called layers of the official checkpoint (``layers`` lists, ``point_level_cross_attention``, the
    key bias of the global graph) are not built.

Extension (the retrospection paper's future work): ``memory=M > 0`` lets the target's decoder input attend to the
target states of the last M steps of its rollout (``models/memory.py``) before it is decoded. ``memory=0`` (the
default) builds nothing of it: the parameters and outputs are those of the model without the option.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from omegaconf import MISSING
from torch import nn

from retrospect.config.bounds import ranged
from retrospect.config.options import options_config
from retrospect.losses import laplace as L
from retrospect.models.base import Prediction, Predictor, StepInputs
from retrospect.models.layers import (
    AGENT_POINT_DIM,
    LANE_VECTOR_DIM,
    MLP,
    DecoderResCat,
    GlobalGraphRes,
    MaskedTransformerDecoder,
    ModeGRUDecoder,
    PolylineGRUEncoder,
    agent_point_features,
    check_inputs,
    ensure_lane_slot,
    init_weights,
    lane_vector_features,
    mlp_head,
)
from retrospect.models.memory import LatentMemory, rollout_memory


@dataclass
class LAformerConfig:
    """Schema of ``conf/model/laformer_*.yaml`` (stored as ``schema/model/laformer``)."""

    _target_: str = "retrospect.models.laformer.LAformer"
    num_modes: int = MISSING  # K
    future_len: int = MISSING  # T_f
    history_len: int = MISSING  # T_h (the model sees T_h + 1 points)
    hidden_dim: int = 64  # H
    fusion_layers: int = 1  # laneGCN layers: 1 nuScenes, 3 Argoverse
    fusion_heads: int = 8
    lane_heads: int = 32  # dense-lane cross-attentions (official nhead=32)
    topk: int = 2  # lanes kept per future step
    latent_dim: int = 2  # official z_size; sampled in training only, zero at eval; 0 removes it
    dropout: float = 0.1  # nn.TransformerDecoderLayer's default, kept by the official code
    attention_dropout: float = 0.0  # official 0.1 (same layers); 0 keeps the fused CPU kernel
    refine: bool = True  # second stage (official ``stage_two``)
    lane_loss_weight: float = 0.9  # 0.9 nuScenes, 10 Argoverse
    offset_loss_weight: float = 5.0
    heading_loss_weight: float = 2.0
    memory: int = ranged(0, ge=0)  # M: attend to the target states of the last M rollout steps; 0 = off


CONFIG = LAformerConfig


class TrajectoryRefinement(nn.Module):
    """Stage 2: [observed past ; stage-1 future] -> MLP(2->H) (+ residual MLP) -> GRU -> offset MLP per step."""

    def __init__(self, hidden: int, future_len: int) -> None:
        super().__init__()
        self.future_len = future_len
        self.inp = MLP(2, hidden)
        self.again = MLP(hidden, hidden)
        self.gru = nn.GRU(hidden, hidden, batch_first=True)
        self.delta = mlp_head(4 * hidden, hidden, 2, depth=3)

    def forward(
        self,
        stage1_states: torch.Tensor,
        stage1_loc: torch.Tensor,
        past: torch.Tensor,
        mode_embed: torch.Tensor,
        local: torch.Tensor,
    ) -> torch.Tensor:
        """stage1_states (N, K, F, H), stage1_loc (N, K, F, 2), past (N, T, 2), mode_embed (N, K, H),
        local (N, H) -> offsets (N, K, F, 2)."""
        n, k, f, h = stage1_states.shape
        full = torch.cat([past[:, None].expand(n, k, *past.shape[1:]), stage1_loc], dim=2)  # (N, K, T+F, 2)
        e = self.inp(full)
        e = e + self.again(e)
        out, _ = self.gru(e.reshape(n * k, -1, h))
        out = out[:, -f:].reshape(n, k, f, h)
        ctx = torch.cat(
            [
                stage1_states,
                out,
                mode_embed[:, :, None].expand(n, k, f, h),
                local[:, None, None].expand(n, k, f, h),
            ],
            dim=-1,
        )
        return self.delta(ctx)


class LAformer(Predictor):
    """LAformer predictor; see the module docstring. Shapes follow ``StepInputs`` and ``Prediction``.

    ``Prediction.aux``: ``stage1_loc`` (N, K, F, 2) before refinement (equal to loc when ``refine`` is off),
    ``lane_log_probs`` (N, F, L') per-step log-probabilities over lanes (L' = max(L, 1); padded lanes ~ -1e9),
    ``lane_valid`` (N, L') and ``lanes`` (N, L', P, 2) as used, ``embedding`` (N, 2H) the target's decoder input;
    with memory ``memory_entry`` (N, 3H), the state this step leaves for the memory of later steps.
    """

    Config = LAformerConfig

    def __init__(self, config: LAformerConfig | None = None, /, **options: Any) -> None:
        """From an ``LAformerConfig`` or, as Hydra instantiates ``model``, from its fields."""
        super().__init__()
        cfg = self.config = options_config(LAformerConfig, config, options, "model.")
        h, num_modes, future_len, latent_dim = cfg.hidden_dim, cfg.num_modes, cfg.future_len, cfg.latent_dim
        self.num_modes, self.future_len, self.history_len = num_modes, future_len, cfg.history_len
        self.hidden_dim, self.topk, self.latent_dim, self.refine = h, cfg.topk, latent_dim, cfg.refine
        self.lane_loss_weight = cfg.lane_loss_weight
        self.offset_loss_weight = cfg.offset_loss_weight
        self.heading_loss_weight = cfg.heading_loss_weight

        self.agent_encoder = PolylineGRUEncoder(AGENT_POINT_DIM, h, residual=True)
        self.lane_encoder = PolylineGRUEncoder(LANE_VECTOR_DIM, h, residual=False)
        dropout, ad, fusion_heads, lane_heads = cfg.dropout, cfg.attention_dropout, cfg.fusion_heads, cfg.lane_heads
        self.agent_to_lane = MaskedTransformerDecoder(h, fusion_heads, h, cfg.fusion_layers, dropout, ad)
        self.lane_to_agent = MaskedTransformerDecoder(h, fusion_heads, h, cfg.fusion_layers, dropout, ad)
        self.global_graph = GlobalGraphRes(h)

        self.lane_attention = MaskedTransformerDecoder(h, lane_heads, h, 1, dropout, ad)
        self.lane_scorer = DecoderResCat(h, 3 * h, future_len)
        self.topk_proj = MLP(h + 1, h)
        self.topk_aggregation = MaskedTransformerDecoder(h, lane_heads, h, 1, dropout, ad)

        self.mode_proj = nn.Sequential(
            nn.Linear(2 * h, num_modes * h), nn.LayerNorm(num_modes * h), nn.ReLU()
        )
        self.pi = mlp_head(2 * h, h, 1, depth=3)
        self.latent = (
            nn.Sequential(nn.Linear(h + latent_dim, h), nn.LayerNorm(h), nn.ReLU())
            if latent_dim > 0
            else None
        )
        self.decoder = ModeGRUDecoder(h, future_len)
        self.refinement = TrajectoryRefinement(h, future_len) if cfg.refine else None
        self.apply(init_weights)
        # built after the rest is initialised: every other parameter comes from the same random draws as without it
        self.memory_size = cfg.memory
        self.memory = LatentMemory(2 * h, 3 * h, cfg.memory) if cfg.memory > 0 else None
        if self.memory is not None:
            self.memory.apply(init_weights)
            self.memory.zero_output()

    # -- encoder -------------------------------------------------------------------------------------------------
    def encode(self, inputs: StepInputs) -> dict[str, torch.Tensor]:
        """Scene encoding: local (N, H) target after fusion, global (N, H) target after the global graph,
        lane_states (N, L', H), lane_valid (N, L'), lanes (N, L', P, 2)."""
        lanes, lane_attr, lane_valid = ensure_lane_slot(
            inputs.lanes, inputs.lane_attributes, inputs.lane_valid
        )
        agent_valid = inputs.agent_mask
        agents = self.agent_encoder(agent_point_features(inputs))  # (N, A, H)
        lane_states = self.lane_encoder(lane_vector_features(lanes, lane_attr))  # (N, L', H)
        lane_states = lane_states + self.agent_to_lane(lane_states, lane_valid, agents, agent_valid)
        agents = agents + self.lane_to_agent(agents, agent_valid, lane_states, lane_valid)
        tokens = torch.cat([agents, lane_states], dim=1)
        token_valid = torch.cat([agent_valid, lane_valid], dim=1)
        glob = self.global_graph(tokens, token_valid)
        return {
            "local": agents[:, 0],
            "global_": glob[:, 0],
            "lane_states": lane_states,
            "lane_valid": lane_valid,
            "lanes": lanes,
        }

    def dense_lane_aware(
        self, local: torch.Tensor, glob: torch.Tensor, lane_states: torch.Tensor, lane_valid: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-step lane scores and the top-k aggregation: -> lane_log_probs (N, F, L'), embedding (N, 2H)."""
        n, l, h = lane_states.shape
        f = self.future_len
        one = local.new_ones(n, 1, dtype=torch.bool)
        attended = lane_states + self.lane_attention(lane_states, lane_valid, local[:, None], one)
        scores = self.lane_scorer(
            torch.cat([glob[:, None].expand(n, l, h), lane_states, attended], dim=-1)
        )  # (N, L', F)
        scores = scores.transpose(1, 2).masked_fill(~lane_valid[:, None], L.MASKED_SCORE)
        log_probs = scores.log_softmax(-1)  # (N, F, L'); uniform over padding when a sample has no lane
        k = min(self.topk, l)
        top_scores, top_idx = log_probs.topk(k, dim=-1)  # (N, F, k)
        pick_valid = lane_valid.gather(1, top_idx.reshape(n, f * k))  # (N, F*k)
        picked = lane_states.gather(1, top_idx.reshape(n, f * k, 1).expand(n, f * k, h))
        # Picks beyond a sample's lane count are zero (as the official code) and masked out of the attention.
        w = pick_valid[..., None].to(picked.dtype)
        tok = self.topk_proj(torch.cat([picked * w, top_scores.reshape(n, f * k, 1) * w], dim=-1))
        agg = glob + self.topk_aggregation(glob[:, None], one, tok, pick_valid)[:, 0]
        return log_probs, torch.cat([glob, agg], dim=-1)

    # -- forward -------------------------------------------------------------------------------------------------
    def forward(self, inputs: StepInputs) -> Prediction:
        check_inputs(inputs, self.history_len, "LAformer.forward")
        enc = self.encode(inputs)
        local = enc["local"]
        log_probs, embedding = self.dense_lane_aware(
            local, enc["global_"], enc["lane_states"], enc["lane_valid"]
        )
        n, h, k = local.shape[0], self.hidden_dim, self.num_modes
        extra = {}
        if self.memory is not None:
            # what this step leaves behind: its state without memory (so every step is computed in this one pass)
            entry = torch.cat([embedding, local], dim=-1)
            view = inputs.memory
            if view is None:
                view = rollout_memory(entry, inputs.num_steps, inputs.transforms, self.memory_size)
            embedding = self.memory(embedding, view)
            extra["memory_entry"] = entry
        modes = self.mode_proj(embedding).view(n, k, h)
        logits = self.pi(torch.cat([local[:, None].expand(n, k, h), modes], dim=-1)).squeeze(-1)  # (N, K)
        if self.latent is not None:
            # Official: z ~ N(0, I) on every forward. Here only in training; zero (the mean) at eval, deterministic.
            z = modes.new_zeros(n, k, self.latent_dim)
            if self.training:
                z.normal_()
            modes = self.latent(torch.cat([modes, z], dim=-1))
        states, loc1, scale = self.decoder(modes, local)
        loc = loc1
        if self.refinement is not None:
            past = inputs.agent_history[:, 0, :, :2] * inputs.agent_history_valid[:, 0, :, None]
            loc = loc1 + self.refinement(states, loc1, past, modes, local)
        return Prediction(
            loc=loc,
            scale=scale,
            logits=logits,
            aux={
                "stage1_loc": loc1,
                "lane_log_probs": log_probs,
                "lane_valid": enc["lane_valid"],
                "lanes": enc["lanes"],
                "embedding": embedding,
                **extra,
            },
        )

    # -- loss ----------------------------------------------------------------------------------------------------
    def loss(self, prediction: Prediction, inputs: StepInputs) -> dict[str, torch.Tensor]:
        """Weighted terms (their sum is ``total``), each a mean over samples with a valid future step:
        ``reg`` Laplace NLL of the best mode (by summed L2 of the final loc), ``cls`` soft-target CE,
        ``lane`` lane_loss_weight x dense lane NLL summed over valid steps (samples with lanes only),
        and with refinement ``offset`` (offset_loss_weight x L2 of the best-mode offset vs gt - stage 1) and
        ``heading`` (heading_loss_weight x -mean cos of the angle error seen from the current position)."""
        gt, valid = inputs.target_future, inputs.target_future_valid
        has_target = valid.any(-1)
        core = L.multimodal_laplace_loss(prediction.loc, prediction.scale, prediction.logits, gt, valid)
        out = {
            "reg": L.sample_mean(core["reg"], has_target),
            "cls": L.sample_mean(core["cls"], has_target),
        }
        aux = prediction.aux
        labels, has_lane = L.nearest_lane_labels(gt, aux["lanes"], aux["lane_valid"])
        out["lane"] = self.lane_loss_weight * L.dense_lane_nll(aux["lane_log_probs"], labels, valid, has_lane)
        if self.refine:
            mode = core["best_mode"]
            delta = prediction.loc - aux["stage1_loc"]
            out["offset"] = self.offset_loss_weight * L.sample_mean(
                L.offset_l2(delta, aux["stage1_loc"], gt, valid, mode), has_target
            )
            origin = inputs.agent_history[:, 0, -1, :2]
            out["heading"] = self.heading_loss_weight * L.sample_mean(
                L.heading_loss(L.gather_mode(prediction.loc, mode), gt, origin, valid), has_target
            )
        out["total"] = sum(out.values())
        return out
