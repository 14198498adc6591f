"""Ret-S: self-attention over the error tokens, then a linear layer to T_f x 2 offsets (shared by all modes)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import nn

from retrospect.config.options import options_config
from retrospect.heads.base import AttentionHeadConfig, ErrorTokenizer, RetrospectionHead
from retrospect.heads.buffer import BufferView


@dataclass
class RetSConfig(AttentionHeadConfig):
    """Schema of ``conf/head/ret_s.yaml`` (stored as ``schema/head/ret_s``)."""

    LABEL: ClassVar[str] = "Ret-S"
    _target_: str = "retrospect.heads.ret_s.RetS"
    name: str = "ret_s"


CONFIG = RetSConfig


class RetS(RetrospectionHead):
    Config = RetSConfig

    def __init__(self, config: RetSConfig | None = None, /, *, future_len: int, buffer_size: int, **options: Any):
        """The options from a ``RetSConfig`` or, as ``build_head`` instantiates it, from its fields; T_f and B from
        the system."""
        super().__init__()
        cfg = self.config = options_config(RetSConfig, config, options, "head.")
        dim, num_heads, num_layers, dropout = cfg.dim, cfg.num_heads, cfg.num_layers, cfg.dropout
        self.tokenizer = ErrorTokenizer(future_len, dim)
        layer = nn.TransformerEncoderLayer(dim, num_heads, 2 * dim, dropout, batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, num_layers, enable_nested_tensor=False)
        # the whole token sequence -> offsets (the paper's "linear layer maps the resulting token sequence")
        self.out = nn.Linear(buffer_size * dim, future_len * 2)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)
        self.future_len = future_len

    def forward(self, loc: torch.Tensor, view: BufferView) -> torch.Tensor:
        tokens = self.encoder(self.tokenizer(view))  # (S, B, D)
        offset = self.out(tokens.flatten(1)).view(-1, 1, self.future_len, 2)
        return offset.expand_as(loc)
