"""Shared pieces of the retrospection heads: the head interface, how a head is built from its config, the options
of the attention heads, the error-token encoder and sinusoidal positional encodings."""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass

import torch
from hydra.utils import instantiate
from omegaconf import MISSING
from torch import nn

from retrospect.config.bounds import ranged
from retrospect.heads.buffer import ENTRY_FEATURES, BufferView

#: The shapes a head takes from the system, which owns them (``ClosedLoopSystem``: T_f and K from its predictor, B
#: its own); a head's constructor names those it needs.
SYSTEM_SHAPES = ("future_len", "buffer_size", "num_modes")


@dataclass
class AttentionHeadConfig:
    """The options of the attention heads (Ret-S, Ret-C); each one's ``CONFIG`` adds its ``_target_`` and ``name``.
    A partial: the system completes it with the shapes it owns (``build_head``)."""

    _target_: str = MISSING
    _partial_: bool = True
    name: str = MISSING  # the head's name in run directories, metrics.json and the tables
    dim: int = ranged(64, ge=1)  # a multiple of num_heads
    num_heads: int = ranged(4, ge=1)
    num_layers: int = ranged(1, ge=1)
    dropout: float = ranged(0.0, ge=0, lt=1)


def build_head(config: dict, **shapes: int) -> "RetrospectionHead":
    """The head of ``config`` (a ``conf/head/`` node, or a checkpoint's ``hparams.head``) with those of the system's
    ``shapes`` (``SYSTEM_SHAPES``) its constructor names. Checkpoints written before the system owned the shapes
    hold ``future_len`` and ``buffer_size`` in the head's config too, equal to the system's by construction: the
    system's win."""
    args = {k: v for k, v in config.items() if k != "name" and k not in SYSTEM_SHAPES}
    factory = instantiate(args, _partial_=True)
    wanted = inspect.signature(factory).parameters
    return factory(**{k: v for k, v in shapes.items() if k in wanted})


def sinusoidal_encoding(positions: torch.Tensor, dim: int) -> torch.Tensor:
    """Vaswani et al.'s encoding of (...,) integer positions -> (..., dim)."""
    half = dim // 2
    freq = torch.exp(-math.log(10000.0) * torch.arange(half, device=positions.device) / max(half, 1))
    angle = positions.to(torch.float32)[..., None] * freq
    enc = torch.cat([angle.sin(), angle.cos()], -1)
    return enc if dim % 2 == 0 else torch.cat([enc, torch.zeros_like(enc[..., :1])], -1)


class ErrorTokenizer(nn.Module):
    """MLP mapping all entries of one buffer step (F points x 8 features) to one token; a learned token stands
    in for steps that do not exist yet (first rollout steps), so attention never sees an empty sequence."""

    def __init__(self, future_len: int, dim: int):
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(future_len * len(ENTRY_FEATURES), dim), nn.ReLU(), nn.Linear(dim, dim), nn.LayerNorm(dim)
        )
        self.empty = nn.Parameter(torch.zeros(dim))
        nn.init.normal_(self.empty, std=0.02)
        self.dim = dim
        # metres -> tens of metres so the MLP starts in a sane range; the "measured" flag stays 0/1
        scale = [1.0 if name == "measured" else 0.1 for name in ENTRY_FEATURES]
        self.register_buffer("feature_scale", torch.tensor(scale), persistent=False)

    def forward(self, view: BufferView) -> torch.Tensor:
        """-> (S, B, D) tokens, slot j-1 = step r-j, with positional encoding of the age j."""
        tokens = self.mlp((view.features * self.feature_scale).flatten(2))
        tokens = torch.where(view.present[..., None], tokens, self.empty.expand(*view.present.shape, -1))
        age = torch.arange(1, view.num_slots + 1, device=tokens.device)
        return tokens + sinusoidal_encoding(age, self.dim)


class RetrospectionHead(nn.Module):
    """``forward(loc (S, K, F, 2), view) -> offsets (S, K, F, 2)`` added to the prediction. The constructor takes
    its config, ``__init__(self, config=None, /, *, <shapes>, **options)`` with ``config/options.py``'s
    ``options_config`` (so its options are declared once, as fields of its ``CONFIG``), and, as keywords, those of
    ``SYSTEM_SHAPES`` it needs."""

    def forward(self, loc: torch.Tensor, view: BufferView) -> torch.Tensor:  # pragma: no cover - interface
        raise NotImplementedError
