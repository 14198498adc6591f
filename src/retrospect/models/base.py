"""The predictor interface: one forward over N = S*R independent step samples, every head works on its output."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import torch
from torch import nn

from retrospect.data.batch import RolloutBatch
from retrospect.losses.laplace import mixture_scores

if TYPE_CHECKING:
    from retrospect.models.memory import MemoryView


@dataclass
class StepInputs:
    """N step samples (N = S*R, flattened scenario-major), each in its own target-centric frame.

    agent_history (N, A, H, 6); agent_history_valid (N, A, H); agent_type (N, A) long; agent_size (N, A, 2);
    agent_mask (N, A); lanes (N, L, P, 2); lane_attributes (N, L, 3); lane_valid (N, L);
    target_future (N, F, 2) and target_future_valid (N, F) (ground truth; used by losses only, never by forward).
    The rollout structure, read by a predictor with memory (models/memory.py): the N samples are N / num_steps
    rollouts of num_steps consecutive steps; transforms (S, R, R, 3, 3) [s, i, j] maps step j's frame into step i's
    (None: one step each). ``memory``: what each sample remembers, given instead by a live predictor (streaming).
    """

    agent_history: torch.Tensor
    agent_history_valid: torch.Tensor
    agent_type: torch.Tensor
    agent_size: torch.Tensor
    agent_mask: torch.Tensor
    lanes: torch.Tensor
    lane_attributes: torch.Tensor
    lane_valid: torch.Tensor
    target_future: torch.Tensor
    target_future_valid: torch.Tensor
    num_steps: int = 1
    transforms: Optional[torch.Tensor] = None
    memory: Optional["MemoryView"] = None

    @staticmethod
    def from_batch(batch: RolloutBatch) -> "StepInputs":
        s, r = batch.num_scenarios, batch.num_steps

        def per_scenario(t: torch.Tensor) -> torch.Tensor:  # (S, ...) -> (S*R, ...)
            return t.unsqueeze(1).expand(s, r, *t.shape[1:]).reshape(s * r, *t.shape[1:])

        def flat(t: torch.Tensor) -> torch.Tensor:  # (S, R, ...) -> (S*R, ...)
            return t.reshape(s * r, *t.shape[2:])

        return StepInputs(
            agent_history=flat(batch.agent_history),
            agent_history_valid=flat(batch.agent_history_valid),
            agent_type=per_scenario(batch.agent_type),
            agent_size=per_scenario(batch.agent_size),
            # per step: an agent is context only where that step's history holds it (see batch.step_views)
            agent_mask=per_scenario(batch.agent_mask) & flat(batch.agent_history_valid).any(-1),
            lanes=flat(batch.lanes),
            lane_attributes=flat(batch.lane_attributes),
            lane_valid=flat(batch.lane_valid),
            target_future=flat(batch.target_future),
            target_future_valid=flat(batch.target_future_valid),
            num_steps=r,
            transforms=batch.transforms,
        )


@dataclass
class Prediction:
    """K trajectory modes per sample, in the sample's own frame.

    loc (N, K, F, 2) final trajectories; scale (N, K, F, 2) Laplace scales (positive); logits (N, K) mode scores
    (unnormalised); aux: model-specific tensors the model's own loss needs (e.g. stage-1 loc, lane scores).
    """

    loc: torch.Tensor
    scale: torch.Tensor
    logits: torch.Tensor
    aux: dict

    @property
    def probs(self) -> torch.Tensor:
        return self.logits.softmax(-1)


class Predictor(nn.Module):
    """Base class: ``forward(inputs) -> Prediction`` never reads ``inputs.target_future``;
    ``loss(prediction, inputs) -> dict`` of named scalar losses, including ``"total"``;
    ``output_loss(loc, prediction, inputs)`` scores a corrected output (a head's) as the predictor's own.
    ``num_modes`` (K) and ``future_len`` (T_f) are read by the system, which builds its head and metrics from them."""

    num_modes: int
    future_len: int

    def forward(self, inputs: StepInputs) -> Prediction:  # pragma: no cover - interface
        raise NotImplementedError

    def loss(self, prediction: Prediction, inputs: StepInputs) -> dict[str, torch.Tensor]:
        """The predictor's own loss. The default scores its output as ``output_loss`` scores a corrected one (a
        predictor with losses of its own, as LAformer's lane and refinement terms, overrides it)."""
        return self.output_loss(prediction.loc, prediction, inputs)

    def output_loss(self, loc: torch.Tensor, prediction: Prediction, inputs: StepInputs) -> dict[str, torch.Tensor]:
        """The loss of ``loc`` (N, K, F, 2), the prediction corrected by a head, scored as this predictor's own
        output: named scalars incl. ``"total"``. The default, for Laplace mixtures: the best mode's Laplace NLL under
        ``prediction.scale`` (``reg``) + soft mode targets over ``prediction.logits`` (``cls``). A predictor whose
        output is not a Laplace mixture overrides it. ``prediction`` comes detached where the head's loss must not
        train the predictor."""
        parts = mixture_scores(loc, prediction.scale, prediction.logits, inputs.target_future, inputs.target_future_valid)
        return {"reg": parts["reg"], "cls": parts["cls"], "total": parts["reg"] + parts["cls"]}
