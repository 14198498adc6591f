"""Ret-C: the current prediction's modes cross-attend to the error tokens, then a linear layer to T_f x 2 offsets
per mode. Seeing the new prediction lets the head tell "similar to before, expect the same error" from "new
manoeuvre, the old error says less"."""

from __future__ import annotations

import torch
from torch import nn

from retrospect.heads.base import ErrorTokenizer, RetrospectionHead, sinusoidal_encoding
from retrospect.heads.buffer import BufferView


class RetC(RetrospectionHead):
    def __init__(self, future_len: int, buffer_size: int, dim: int = 64, num_heads: int = 4, num_layers: int = 1,
                 dropout: float = 0.0):  # fmt: skip
        super().__init__()
        self.tokenizer = ErrorTokenizer(future_len, dim)
        self.query = nn.Sequential(nn.Linear(future_len * 2, dim), nn.ReLU(), nn.Linear(dim, dim), nn.LayerNorm(dim))
        layer = nn.TransformerDecoderLayer(dim, num_heads, 2 * dim, dropout, batch_first=True, norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, num_layers)
        self.out = nn.Linear(dim, future_len * 2)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)
        self.future_len, self.dim = future_len, dim

    def forward(self, loc: torch.Tensor, view: BufferView) -> torch.Tensor:
        s, k = loc.shape[:2]
        memory = self.tokenizer(view)  # (S, B, D), encoded with ages 1..B
        # queries: the current modes at age 0 (the positional encoding puts "now" before the buffer's past)
        q = self.query(0.1 * loc.flatten(2)) + sinusoidal_encoding(torch.zeros(1, device=loc.device), self.dim)
        out = self.decoder(q, memory)  # modes self-attend, then cross-attend to the errors
        return self.out(out).view(s, k, self.future_len, 2)
