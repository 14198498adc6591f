"""Ret-C: the current prediction's modes cross-attend to the error tokens, then a linear layer to T_f x 2 offsets
per mode. Seeing the new prediction lets the head tell "similar to before, expect the same error" from "new
manoeuvre, the old error says less".

Only cross-attention, as in the paper: the modes do not attend to each other, so with an empty buffer the head can
only apply a per-mode function of that mode's own trajectory (a refinement), never reshuffle the mode set.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import nn

from retrospect.config.options import options_config
from retrospect.heads.base import AttentionHeadConfig, ErrorTokenizer, RetrospectionHead, sinusoidal_encoding
from retrospect.heads.buffer import BufferView


@dataclass
class RetCConfig(AttentionHeadConfig):
    """Schema of ``conf/head/ret_c.yaml`` (stored as ``schema/head/ret_c``)."""

    LABEL: ClassVar[str] = "Ret-C"
    _target_: str = "retrospect.heads.ret_c.RetC"
    name: str = "ret_c"


CONFIG = RetCConfig


class CrossAttentionBlock(nn.Module):
    """Pre-norm cross-attention from queries to memory, then a feed-forward layer, both residual."""

    def __init__(self, dim: int, num_heads: int, dropout: float):
        super().__init__()
        self.norm_q, self.norm_m, self.norm_ff = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, num_heads, dropout=dropout, batch_first=True)
        self.ff = nn.Sequential(nn.Linear(dim, 2 * dim), nn.ReLU(), nn.Dropout(dropout), nn.Linear(2 * dim, dim))

    def forward(self, query: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        m = self.norm_m(memory)
        query = query + self.attn(self.norm_q(query), m, m, need_weights=False)[0]
        return query + self.ff(self.norm_ff(query))


class RetC(RetrospectionHead):
    Config = RetCConfig

    def __init__(self, config: RetCConfig | None = None, /, *, future_len: int, **options: Any):
        """The options from a ``RetCConfig`` or, as ``build_head`` instantiates it, from its fields; T_f from the
        system."""
        super().__init__()
        cfg = self.config = options_config(RetCConfig, config, options, "head.")
        dim, num_heads, num_layers, dropout = cfg.dim, cfg.num_heads, cfg.num_layers, cfg.dropout
        self.tokenizer = ErrorTokenizer(future_len, dim)
        self.query = nn.Sequential(nn.Linear(future_len * 2, dim), nn.ReLU(), nn.Linear(dim, dim), nn.LayerNorm(dim))
        self.blocks = nn.ModuleList(CrossAttentionBlock(dim, num_heads, dropout) for _ in range(num_layers))
        self.out = nn.Linear(dim, future_len * 2)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)
        self.future_len, self.dim = future_len, dim

    def forward(self, loc: torch.Tensor, view: BufferView) -> torch.Tensor:
        s, k = loc.shape[:2]
        memory = self.tokenizer(view)  # (S, B, D), encoded with ages 1..B
        # queries: the current modes at age 0 (the positional encoding puts "now" before the buffer's past)
        q = self.query(0.1 * loc.flatten(2)) + sinusoidal_encoding(torch.zeros(1, device=loc.device), self.dim)
        for block in self.blocks:
            q = block(q, memory)
        return self.out(q).view(s, k, self.future_len, 2)
