"""Shared building blocks of the predictors: MLPs, polyline encoders, masked attention, the mode GRU decoder.

Everything here is vectorised over arbitrary leading dimensions; masks are bool with True = real token.
Masked attention uses a finite additive bias (not ``-inf``) and zeroes the update of a query row with no real key,
so padded tokens never change real ones and fully masked rows stay finite (no NaN from an empty softmax).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from retrospect.data.batch import AGENT_FEATURES
from retrospect.data.scenario import LANE_ATTRIBUTES, AgentType
from retrospect.errors import RetrospectError
from retrospect.models.base import StepInputs

#: Additive attention bias of a padded key: exp(-1e9 - max) is exactly 0 in float32, yet finite.
MASK_BIAS = -1e9
NUM_AGENT_TYPES = len(AgentType)
#: Per-point agent features fed to the polyline encoders: AGENT_FEATURES, displacement from the previous point (2),
#: point valid flag (1), agent type one-hot, agent size (length, width).
AGENT_POINT_DIM = len(AGENT_FEATURES) + 2 + 1 + NUM_AGENT_TYPES + 2
#: Per-vector lane features: start xy, end xy, unit direction (2), relative position along the segment (1),
#: lane attributes (``LANE_ATTRIBUTES``, speed limit scaled by ``SPEED_LIMIT_SCALE``).
LANE_VECTOR_DIM = 4 + 2 + 1 + len(LANE_ATTRIBUTES)
#: Speed limits come in m/s; scaled to O(1) like the other attributes (is_intersection, turn in {-1, 0, 1}).
SPEED_LIMIT_SCALE = 1.0 / 30.0


class PredictorInputError(RetrospectError, ValueError):
    """The StepInputs given to a predictor do not match its configuration (history length, feature sizes)."""


class PredictorConfigError(RetrospectError, ValueError):
    """A predictor's hyperparameters are inconsistent (e.g. a hidden size not divisible by the head count)."""


def check_inputs(inputs: StepInputs, history_len: int, where: str) -> None:
    """Raise ``PredictorInputError`` when the inputs' layout disagrees with the model (no device sync)."""
    n, _a, h, c = inputs.agent_history.shape
    if h != history_len + 1:
        raise PredictorInputError(
            f"{where}: agent_history has {h} points per agent, the model was built for history_len={history_len} "
            f"(= {history_len + 1} points). Set model.history_len to data.history ({h - 1})."
        )
    if c != len(AGENT_FEATURES):
        raise PredictorInputError(
            f"{where}: agent_history has {c} features per point, expected {len(AGENT_FEATURES)} {AGENT_FEATURES}."
        )
    if inputs.lanes.dim() != 4 or inputs.lanes.shape[0] != n or inputs.lanes.shape[-1] != 2:
        raise PredictorInputError(
            f"{where}: lanes must be (N={n}, L, P, 2), got {tuple(inputs.lanes.shape)}."
        )
    if inputs.lane_attributes.shape[-1] != len(LANE_ATTRIBUTES):
        raise PredictorInputError(
            f"{where}: lane_attributes has {inputs.lane_attributes.shape[-1]} columns, expected "
            f"{len(LANE_ATTRIBUTES)} {LANE_ATTRIBUTES}."
        )


def ensure_lane_slot(
    lanes: torch.Tensor, lane_attributes: torch.Tensor, lane_valid: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A data set without lanes may give L = 0; add one padded (invalid) slot so every op has a non-empty axis."""
    if lanes.shape[1] > 0:
        return lanes, lane_attributes, lane_valid
    n, _, p, _ = lanes.shape
    p = max(p, 2)
    return (
        lanes.new_zeros(n, 1, p, 2),
        lane_attributes.new_zeros(n, 1, lane_attributes.shape[-1]),
        lane_valid.new_zeros(n, 1),
    )


def agent_point_features(inputs: StepInputs) -> torch.Tensor:
    """Per-point agent features (N, A, H, AGENT_POINT_DIM); zero at invalid points apart from type and size."""
    hist = inputs.agent_history
    valid = inputs.agent_history_valid
    xy = hist[..., :2]
    both = valid[..., 1:] & valid[..., :-1]
    disp = torch.where(both[..., None], xy[..., 1:, :] - xy[..., :-1, :], torch.zeros_like(xy[..., 1:, :]))
    disp = torch.cat([torch.zeros_like(xy[..., :1, :]), disp], dim=-2)
    h = hist.shape[2]
    static = torch.cat(
        [F.one_hot(inputs.agent_type, NUM_AGENT_TYPES).to(hist.dtype), inputs.agent_size], dim=-1
    )  # (N, A, 6)
    static = static[:, :, None].expand(-1, -1, h, -1)
    feat = torch.cat([hist * valid[..., None], disp, valid[..., None].to(hist.dtype), static], dim=-1)
    return feat * inputs.agent_mask[:, :, None, None].to(hist.dtype)


def lane_vector_features(lanes: torch.Tensor, lane_attributes: torch.Tensor) -> torch.Tensor:
    """Vectors between consecutive lane points: lanes (N, L, P, 2) -> (N, L, P-1, LANE_VECTOR_DIM)."""
    start, end = lanes[:, :, :-1], lanes[:, :, 1:]
    d = end - start
    unit = d / torch.linalg.vector_norm(d, dim=-1, keepdim=True).clamp_min(1e-6)
    n_vec = start.shape[2]
    pos = (
        torch.linspace(0.0, 1.0, n_vec, device=lanes.device, dtype=lanes.dtype)
        if n_vec > 1
        else lanes.new_zeros(1)
    )
    pos = pos.view(1, 1, n_vec, 1).expand(*start.shape[:2], n_vec, 1)
    attr = lane_attributes * lane_attributes.new_tensor([1.0, SPEED_LIMIT_SCALE, 1.0])
    attr = attr[:, :, None].expand(-1, -1, n_vec, -1)
    return torch.cat([start, end, unit, pos, attr], dim=-1)


class MLP(nn.Module):
    """Linear -> LayerNorm -> ReLU (the official LAformer ``MLP`` block)."""

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__()
        self.linear = nn.Linear(in_dim, out_dim)
        self.norm = nn.LayerNorm(out_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.norm(self.linear(x)))


def mlp_head(in_dim: int, hidden: int, out_dim: int, depth: int = 2) -> nn.Sequential:
    """``depth - 1`` x (Linear, LayerNorm, ReLU) then a plain Linear to ``out_dim``."""
    layers: list[nn.Module] = []
    d = in_dim
    for _ in range(depth - 1):
        layers += [nn.Linear(d, hidden), nn.LayerNorm(hidden), nn.ReLU(inplace=True)]
        d = hidden
    layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


class DecoderResCat(nn.Module):
    """``fc([x ; MLP(x)])``: LAformer's scoring head."""

    def __init__(self, hidden: int, in_dim: int, out_dim: int) -> None:
        super().__init__()
        self.mlp = MLP(in_dim, hidden)
        self.fc = nn.Linear(hidden + in_dim, out_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(torch.cat([x, self.mlp(x)], dim=-1))


class PolylineGRUEncoder(nn.Module):
    """A polyline (..., S, in_dim) -> embedding (..., H): MLP, optional second MLP, 2-layer GRU, last hidden state.

    ``residual=True`` adds the second MLP as a residual (LAformer agents), ``False`` applies it in sequence
    (LAformer lanes, ``point_level-4-3``); ``second_mlp=False`` leaves it out.
    """

    def __init__(
        self, in_dim: int, hidden: int, num_layers: int = 2, second_mlp: bool = True, residual: bool = True
    ) -> None:
        super().__init__()
        self.inp = MLP(in_dim, hidden)
        self.again = MLP(hidden, hidden) if second_mlp else None
        self.residual = residual
        self.gru = nn.GRU(hidden, hidden, num_layers=num_layers, batch_first=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        lead, (s, c) = x.shape[:-2], x.shape[-2:]
        h = self.inp(x.reshape(-1, s, c))
        if self.again is not None:
            h = h + self.again(h) if self.residual else self.again(h)
        _, hn = self.gru(h)
        return hn[-1].reshape(*lead, -1)


def key_bias(key_valid: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """Additive attention bias (B, 1, 1, S) from a key mask (B, S): 0 for real keys, ``MASK_BIAS`` for padding."""
    return torch.zeros(key_valid.shape, dtype=dtype, device=key_valid.device).masked_fill(
        ~key_valid, MASK_BIAS
    )[:, None, None, :]


class MaskedMultiheadAttention(nn.Module):
    """Multi-head attention with key padding; same parameters as ``nn.MultiheadAttention`` (in/out projections).

    A query whose keys are all padding gets an exact zero update.
    """

    def __init__(self, dim: int, heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        if dim % heads:
            raise PredictorConfigError(
                f"MaskedMultiheadAttention: hidden size {dim} is not divisible by {heads} heads; choose "
                "model.hidden_dim as a multiple of model.fusion_heads and model.lane_heads."
            )
        self.heads, self.dropout = heads, dropout
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, query: torch.Tensor, key: torch.Tensor, key_valid: torch.Tensor) -> torch.Tensor:
        """query (B, T, D), key (B, S, D), key_valid (B, S) -> (B, T, D)."""
        b, t, d = query.shape
        s = key.shape[1]
        if s == 1 and not (self.training and self.dropout > 0):
            # One key: its softmax weight is exactly 1, so attention is out(v(key)) for every query (skips q, SDPA).
            v = F.linear(key, self.kv.weight[d:], self.kv.bias[d:])
            return (self.out(v) * key_valid.to(v.dtype)[..., None]).expand(b, t, d)
        q = self.q(query).view(b, t, self.heads, -1).transpose(1, 2)
        k, v = self.kv(key).view(b, s, 2, self.heads, -1).permute(2, 0, 3, 1, 4)
        o = F.scaled_dot_product_attention(
            q, k, v, attn_mask=key_bias(key_valid, q.dtype), dropout_p=self.dropout if self.training else 0.0
        )
        o = self.out(o.transpose(1, 2).reshape(b, t, d))
        return o * key_valid.any(-1).to(o.dtype)[:, None, None]


class MaskedTransformerDecoderLayer(nn.Module):
    """Post-norm decoder layer like ``nn.TransformerDecoderLayer`` (self-attn, cross-attn, ReLU FF), with masks.

    ``dropout`` acts on the sublayer outputs and the FF hidden layer, ``attention_dropout`` on the attention weights
    (``nn.TransformerDecoderLayer`` uses one value for both). Attention-weight dropout forces the unfused attention
    kernel, 2-4x slower on CPU for LAformer's 32-head lane attention.
    """

    def __init__(
        self, dim: int, heads: int, ff_dim: int, dropout: float, attention_dropout: float = 0.0
    ) -> None:
        super().__init__()
        self.self_attn = MaskedMultiheadAttention(dim, heads, attention_dropout)
        self.cross_attn = MaskedMultiheadAttention(dim, heads, attention_dropout)
        self.ff = nn.Sequential(
            nn.Linear(dim, ff_dim), nn.ReLU(inplace=True), nn.Dropout(dropout), nn.Linear(ff_dim, dim)
        )
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.drop = nn.Dropout(dropout)

    def forward(
        self, x: torch.Tensor, x_valid: torch.Tensor, memory: torch.Tensor, memory_valid: torch.Tensor
    ) -> torch.Tensor:
        x = self.norm1(x + self.drop(self.self_attn(x, x, x_valid)))
        x = self.norm2(x + self.drop(self.cross_attn(x, memory, memory_valid)))
        return self.norm3(x + self.drop(self.ff(x)))


class MaskedTransformerDecoder(nn.Module):
    """A stack of ``MaskedTransformerDecoderLayer`` (x (B, T, D) attends to itself, then to memory (B, S, D))."""

    def __init__(
        self,
        dim: int,
        heads: int,
        ff_dim: int,
        num_layers: int,
        dropout: float,
        attention_dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.layers = nn.ModuleList(
            [
                MaskedTransformerDecoderLayer(dim, heads, ff_dim, dropout, attention_dropout)
                for _ in range(num_layers)
            ]
        )

    def forward(
        self, x: torch.Tensor, x_valid: torch.Tensor, memory: torch.Tensor, memory_valid: torch.Tensor
    ) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x, x_valid, memory, memory_valid)
        return x


class SingleHeadSelfAttention(nn.Module):
    """LAformer's ``GlobalGraph`` head: q (with bias), k (without: the official forward drops the key bias), v."""

    def __init__(self, dim: int, head_dim: int) -> None:
        super().__init__()
        self.q = nn.Linear(dim, head_dim)
        self.k = nn.Linear(dim, head_dim, bias=False)
        self.v = nn.Linear(dim, head_dim)

    def forward(self, x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """x (B, S, D), valid (B, S) -> (B, S, head_dim)."""
        o = F.scaled_dot_product_attention(
            self.q(x)[:, None], self.k(x)[:, None], self.v(x)[:, None], attn_mask=key_bias(valid, x.dtype)
        )[:, 0]
        return o * valid.any(-1).to(o.dtype)[:, None, None]


class GlobalGraphRes(nn.Module):
    """Two single-head self-attentions of size H/2 over all tokens, concatenated back to H (no residual)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.a = SingleHeadSelfAttention(dim, dim // 2)
        self.b = SingleHeadSelfAttention(dim, dim - dim // 2)

    def forward(self, x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.a(x, valid), self.b(x, valid)], dim=-1)


class ModeGRUDecoder(nn.Module):
    """K mode embeddings -> per-step Laplace parameters: a GRU(H, H) unrolled over F steps with the mode embedding
    as input at every step and ``init`` as initial state; loc and scale heads (scale = ELU + 1 + min_scale), loc as
    the running sum of per-step displacements."""

    def __init__(self, hidden: int, future_len: int, min_scale: float = 1e-3) -> None:
        super().__init__()
        self.future_len, self.min_scale = future_len, min_scale
        self.gru = nn.GRU(hidden, hidden, batch_first=True)
        self.loc = mlp_head(hidden, hidden, 2)
        self.scale = mlp_head(hidden, hidden, 2)

    def forward(
        self, mode_embed: torch.Tensor, init: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """mode_embed (N, K, H), init (N, H) -> states (N, K, F, H), loc (N, K, F, 2), scale (N, K, F, 2)."""
        n, k, h = mode_embed.shape
        seq = mode_embed.reshape(n * k, 1, h).expand(n * k, self.future_len, h)
        h0 = init[:, None].expand(n, k, h).reshape(1, n * k, h).contiguous()
        out, _ = self.gru(seq, h0)
        out = out.reshape(n, k, self.future_len, h)
        scale = F.elu(self.scale(out), alpha=1.0) + 1.0 + self.min_scale
        # Per-step displacements, integrated: a trajectory 60 m long is 12 outputs of ~5 m rather than one output
        # of 60 m, which the network reaches in a few CPU epochs instead of tens (the official code regresses
        # positions directly and trains 50 epochs on 8 GPUs).
        loc = torch.cumsum(self.loc(out), dim=-2)
        return out, loc, scale


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def init_weights(module: nn.Module) -> None:
    """Xavier-uniform linear weights and zero biases, as the official ``init_weights`` does for Linear layers."""
    if isinstance(module, nn.Linear):
        nn.init.xavier_uniform_(module.weight)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
