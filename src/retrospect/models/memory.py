"""Latent memory (the paper's future work; RealMotion's scene stream): a predictor's target state of the last M
rollout steps, attended by the current step's target embedding before it is decoded.

The entry a step leaves behind is its own state computed *without* memory, so all S*R step samples still go through
the predictor in one pass; step r then reads the entries of steps r-1 .. r-M of its own rollout (a causal mask over
the R steps: nothing of a later step, nothing of the ground truth). Each entry lies in the frame of its own step, so
its token also encodes where that frame is in step r's (dx, dy, heading of ``RolloutBatch.transforms[s, r, r-j]``)
and its age j. Like the error buffer, memory exists from the second step on; a step without memory is left exactly
as it was, and the output layer starts at zero, so a fresh memory is the identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from retrospect.heads.base import sinusoidal_encoding
from retrospect.models.layers import MLP, MaskedMultiheadAttention, PredictorInputError, mlp_head

#: Metres -> tens of metres, as the error tokens scale theirs, so the pose MLP starts in a sane range.
POSITION_SCALE = 0.1
#: Per memory token: where the remembered step's frame lies in the current one (x, y, cos and sin of its heading).
POSE_FEATURES = ("dx", "dy", "cos_heading", "sin_heading")
#: Heads of the memory's cross-attention (the query, 2 x hidden_dim for LAformer, splits evenly into them).
MEMORY_HEADS = 4


@dataclass
class MemoryView:
    """What N step samples remember: ``entries`` (N, M, E) the states left by the steps 1..M back (slot j-1 holds the
    step j back), ``transforms`` (N, M, 3, 3) from each entry's frame into the sample's, ``present`` (N, M) bool."""

    entries: torch.Tensor
    transforms: torch.Tensor
    present: torch.Tensor


def rollout_memory(entries: torch.Tensor, num_steps: int, transforms: torch.Tensor | None, size: int) -> MemoryView:
    """The memory of every step sample of a rollout batch. ``entries`` (S*R, E) scenario-major (as ``StepInputs``),
    ``transforms`` (S, R, R, 3, 3) with [s, i, j] mapping step j's frame into step i's: step r holds steps
    r-1 .. r-size of its own rollout, present where they exist."""
    n, e = entries.shape
    if n % num_steps:
        raise PredictorInputError(f"rollout_memory: {n} step samples are not whole rollouts of num_steps={num_steps}")
    s, r = n // num_steps, num_steps
    device = entries.device
    steps = torch.arange(r, device=device)[:, None]
    past = steps - torch.arange(1, size + 1, device=device)[None, :]  # (R, M): the step j back
    present = (past >= 0).expand(s, r, size)
    past = past.clamp_min(0)
    if transforms is None:
        if r > 1:
            raise PredictorInputError(f"rollout_memory: {r} steps per rollout but no transforms between their frames; "
                                      "build StepInputs with StepInputs.from_batch")  # fmt: skip
        transforms = torch.eye(3, device=device, dtype=entries.dtype).expand(s, 1, 1, 3, 3)
    if transforms.shape != (s, r, r, 3, 3):
        raise PredictorInputError(f"rollout_memory: transforms have shape {tuple(transforms.shape)}, expected "
                                  f"{(s, r, r, 3, 3)} for {s} rollouts of {r} steps")  # fmt: skip
    gathered = entries.view(s, r, e)[:, past]  # (S, R, M, E)
    moved = transforms[:, steps.expand(r, size), past]  # (S, R, M, 3, 3): frame of step r-j -> frame of step r
    return MemoryView(gathered.reshape(n, size, e), moved.reshape(n, size, 3, 3), present.reshape(n, size))


def pose_features(transforms: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) frame transforms -> (..., 4) ``POSE_FEATURES`` (positions scaled by ``POSITION_SCALE``)."""
    shift = transforms[..., :2, 2] * POSITION_SCALE
    return torch.cat([shift, transforms[..., 0, 0, None], transforms[..., 1, 0, None]], -1)


class LatentMemory(nn.Module):
    """``forward(query (N, D), view) -> (N, D)``: the query plus a cross-attention over the remembered steps' tokens
    (entry MLP + pose MLP + sinusoidal age), through an output layer that starts at zero."""

    def __init__(self, query_dim: int, entry_dim: int, size: int, heads: int = MEMORY_HEADS) -> None:
        super().__init__()
        self.size, self.query_dim, self.entry_dim = size, query_dim, entry_dim
        self.entry = MLP(entry_dim, query_dim)
        self.pose = mlp_head(len(POSE_FEATURES), query_dim, query_dim)
        self.attention = MaskedMultiheadAttention(query_dim, heads)
        self.zero_output()

    def zero_output(self) -> None:
        """The attention's output layer to zero: memory adds nothing until it has trained."""
        nn.init.zeros_(self.attention.out.weight)
        nn.init.zeros_(self.attention.out.bias)

    def forward(self, query: torch.Tensor, view: MemoryView) -> torch.Tensor:
        m = view.present.shape[1]
        age = sinusoidal_encoding(torch.arange(1, m + 1, device=query.device), self.query_dim).to(query.dtype)
        tokens = self.entry(view.entries) + self.pose(pose_features(view.transforms).to(query.dtype)) + age
        # a sample with no remembered step gets an exact zero update (MaskedMultiheadAttention)
        return query + self.attention(query[:, None], tokens, view.present)[:, 0]
