"""Displacement metrics (minADE_K, minFDE_K, miss rate) with switchable conventions, per rollout step.

The anchors disagree on the definitions (see docs/ANCHORS.md, "Metric definitions differ across anchors"), so both
choices are switches, QCNet style:

* ``min_criterion="ADE"`` (nuScenes devkit): minADE is the minimum over modes of ADE, minFDE the minimum over modes
  of FDE; the two may come from different modes.
* ``min_criterion="FDE"`` (argoverse-api / av2): the mode with the smallest FDE is chosen; minADE is that mode's ADE
  and minFDE its FDE.
* ``miss_criterion="FDE"`` (argoverse-api, LAformer, HiVT): a miss when the min-FDE mode's final displacement is
  ``> miss_threshold``.
* ``miss_criterion="MAXDE"`` (nuScenes devkit): a miss when for every mode the largest pointwise displacement is
  ``>= miss_threshold``.

Top-K: with probabilities and K smaller than the number of modes, the K most likely modes are kept (nuScenes, QCNet);
without probabilities the first K modes are kept (argoverse-api "as given").

Masking: ADE averages over the valid future steps only, FDE is taken at the last valid step and MAXDE is the maximum
over valid steps. A sample without any valid future step has no defined error: it is excluded from every mean and
counted (``DisplacementErrors.num_excluded``, ``RolloutDisplacementMetrics.excluded``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torchmetrics import Metric
from torchmetrics.utilities import rank_zero_warn

from retrospect.errors import RetrospectError

MinCriterion = Literal["ADE", "FDE"]
MissCriterion = Literal["FDE", "MAXDE"]
MIN_CRITERIA = ("ADE", "FDE")
MISS_CRITERIA = ("FDE", "MAXDE")
#: Keys of ``RolloutDisplacementMetrics.compute()``.
METRIC_NAMES = ("minADE", "minFDE", "MR")


class MetricInputError(RetrospectError, ValueError):
    """Inputs to a metric have the wrong shape, dtype or settings."""


@dataclass
class DisplacementErrors:
    """Per-sample results of ``displacement_errors`` for N samples.

    min_ade (N,) float, min_fde (N,) float: NaN where ``evaluated`` is False;
    miss (N,) bool: False where ``evaluated`` is False;
    evaluated (N,) bool: the sample has at least one valid future step (the others are excluded from every mean).
    """

    min_ade: torch.Tensor
    min_fde: torch.Tensor
    miss: torch.Tensor
    evaluated: torch.Tensor

    @property
    def num_excluded(self) -> int:
        return int((~self.evaluated).sum())


def _check_settings(
    k: int, min_criterion: str, miss_criterion: str, miss_threshold: float, where: str
) -> None:
    if not isinstance(k, int) or isinstance(k, bool) or k < 1:
        raise MetricInputError(f"{where}: k must be a positive int, got {k!r}")
    if min_criterion not in MIN_CRITERIA:
        raise MetricInputError(f"{where}: min_criterion must be one of {MIN_CRITERIA}, got {min_criterion!r}")
    if miss_criterion not in MISS_CRITERIA:
        raise MetricInputError(
            f"{where}: miss_criterion must be one of {MISS_CRITERIA}, got {miss_criterion!r}"
        )
    if not miss_threshold > 0:
        raise MetricInputError(f"{where}: miss_threshold must be positive (metres), got {miss_threshold!r}")


def _shape_error(name: str, tensor: torch.Tensor, expected: str, where: str) -> MetricInputError:
    return MetricInputError(
        f"{where}: {name} has shape {tuple(tensor.shape)} {tensor.dtype}, expected {expected}; "
        "pass predictions and ground truth in the same frame with matching N, K and F"
    )


def _check_inputs(
    pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor, probs: torch.Tensor | None, k: int, where: str
) -> None:
    for name, t in (("pred", pred), ("gt", gt), ("valid", valid), ("probs", probs)):
        if t is not None and not isinstance(t, torch.Tensor):
            raise MetricInputError(f"{where}: {name} must be a torch.Tensor, got {type(t).__name__}")
    if pred.ndim != 4 or pred.shape[-1] != 2 or not pred.is_floating_point():
        raise _shape_error("pred", pred, "(N, K, F, 2) float", where)
    n, modes, f, _ = pred.shape
    if tuple(gt.shape) != (n, f, 2) or not gt.is_floating_point():
        raise _shape_error("gt", gt, f"({n}, {f}, 2) float", where)
    if tuple(valid.shape) != (n, f) or valid.dtype != torch.bool:
        raise _shape_error("valid", valid, f"({n}, {f}) bool", where)
    if probs is not None and (tuple(probs.shape) != (n, modes) or not probs.is_floating_point()):
        raise _shape_error("probs", probs, f"({n}, {modes}) float", where)
    if k > modes:
        raise MetricInputError(
            f"{where}: k={k} but the prediction has only {modes} modes; lower k or predict more modes"
        )


def displacement_errors(
    pred: torch.Tensor,
    gt: torch.Tensor,
    valid: torch.Tensor,
    probs: torch.Tensor | None,
    k: int,
    min_criterion: MinCriterion = "ADE",
    miss_criterion: MissCriterion = "FDE",
    miss_threshold: float = 2.0,
) -> DisplacementErrors:
    """Per-sample minADE_k, minFDE_k and miss of N multi-modal predictions.

    pred (N, K, F, 2) predicted positions; gt (N, F, 2) ground truth (any value where invalid, NaN included);
    valid (N, F) bool; probs (N, K) mode probabilities or scores (only their order matters) or None; k the number
    of modes scored. See the module docstring for the conventions.
    """
    where = "displacement_errors"
    _check_settings(k, min_criterion, miss_criterion, miss_threshold, where)
    _check_inputs(pred, gt, valid, probs, k, where)
    n, modes, f, _ = pred.shape

    if k < modes:
        if probs is not None:
            keep = probs.topk(k, dim=-1).indices  # (N, k)
        else:
            keep = torch.arange(k, device=pred.device).expand(n, k)
        pred = pred.gather(1, keep[:, :, None, None].expand(n, k, f, 2))

    dist = torch.linalg.vector_norm(pred - gt[:, None], dim=-1)  # (N, k, F)
    # torch.where (not multiplication) so NaN ground truth at invalid steps cannot leak into the sums.
    dist = torch.where(valid[:, None], dist, torch.zeros((), dtype=dist.dtype, device=dist.device))
    num_valid = valid.sum(-1)  # (N,)
    evaluated = num_valid > 0

    ade = dist.sum(-1) / num_valid.clamp(min=1)[:, None].to(dist.dtype)  # (N, k)
    # Index of the last valid step: argmax of step_number * valid (0 for samples without valid steps, masked later).
    steps = torch.arange(1, f + 1, device=valid.device)
    last = (valid.long() * steps).argmax(-1)  # (N,)
    fde = dist.gather(2, last[:, None, None].expand(n, dist.shape[1], 1)).squeeze(-1)  # (N, k)

    min_fde, best = fde.min(-1)
    if min_criterion == "ADE":
        min_ade = ade.min(-1).values
    else:
        min_ade = ade.gather(1, best[:, None]).squeeze(1)

    if miss_criterion == "FDE":
        miss = min_fde > miss_threshold
    else:
        miss = (dist.amax(-1) >= miss_threshold).all(-1)

    nan = torch.full((), float("nan"), dtype=dist.dtype, device=dist.device)
    return DisplacementErrors(
        min_ade=torch.where(evaluated, min_ade, nan),
        min_fde=torch.where(evaluated, min_fde, nan),
        miss=miss & evaluated,
        evaluated=evaluated,
    )


class RolloutDisplacementMetrics(Metric):
    """minADE_k, minFDE_k and MR per rollout step, accumulated as sums and counts (exact under DDP).

    ``update(pred (S, R, K, F, 2), probs (S, R, K) or None, gt (S, R, F, 2), valid (S, R, F) bool)``;
    ``compute() -> {"minADE": (R,), "minFDE": (R,), "MR": (R,)}``, the mean over evaluated samples of each step (NaN
    for a step that has seen none). Samples without a valid future step are excluded and counted in ``excluded``.
    """

    full_state_update = False
    higher_is_better = False
    is_differentiable = False

    ade_sum: torch.Tensor
    fde_sum: torch.Tensor
    miss_sum: torch.Tensor
    count: torch.Tensor
    excluded: torch.Tensor

    def __init__(
        self,
        num_steps: int,
        k: int,
        min_criterion: MinCriterion = "ADE",
        miss_criterion: MissCriterion = "FDE",
        miss_threshold: float = 2.0,
        **kwargs,  # torchmetrics' own options (sync_on_compute, process_group, ...), passed through unchanged
    ) -> None:
        super().__init__(**kwargs)
        if not isinstance(num_steps, int) or isinstance(num_steps, bool) or num_steps < 1:
            raise MetricInputError(
                f"RolloutDisplacementMetrics: num_steps must be a positive int, got {num_steps!r}"
            )
        _check_settings(k, min_criterion, miss_criterion, miss_threshold, "RolloutDisplacementMetrics")
        self.num_steps = num_steps
        self.k = k
        self.min_criterion = min_criterion
        self.miss_criterion = miss_criterion
        self.miss_threshold = float(miss_threshold)
        # float64 sums: a test set of 1e5+ samples summed in float32 loses digits the tables report.
        for name in ("ade_sum", "fde_sum", "miss_sum"):
            self.add_state(name, torch.zeros(num_steps, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", torch.zeros(num_steps, dtype=torch.long), dist_reduce_fx="sum")
        self.add_state("excluded", torch.zeros(num_steps, dtype=torch.long), dist_reduce_fx="sum")

    def update(
        self, pred: torch.Tensor, probs: torch.Tensor | None, gt: torch.Tensor, valid: torch.Tensor
    ) -> None:
        where = "RolloutDisplacementMetrics.update"
        if not isinstance(pred, torch.Tensor) or pred.ndim != 5:
            shape = tuple(pred.shape) if isinstance(pred, torch.Tensor) else type(pred).__name__
            raise MetricInputError(f"{where}: pred must be (S, R, K, F, 2), got {shape}")
        s, r, modes, f, _ = pred.shape
        if r != self.num_steps:
            raise MetricInputError(
                f"{where}: pred has {r} rollout steps but the metric was built with num_steps={self.num_steps}"
            )
        expected = {"gt": (s, r, f, 2), "valid": (s, r, f), "probs": (s, r, modes)}
        for name, t in (("gt", gt), ("valid", valid), ("probs", probs)):
            if t is None and name == "probs":
                continue
            if not isinstance(t, torch.Tensor) or tuple(t.shape) != expected[name]:
                shape = tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__
                raise MetricInputError(f"{where}: {name} has shape {shape}, expected {expected[name]}")

        # Step-major flattening keeps each rollout step's samples contiguous for the per-step sums below.
        def flat(t: torch.Tensor) -> torch.Tensor:  # (S, R, ...) -> (R*S, ...)
            return t.detach().transpose(0, 1).reshape(s * r, *t.shape[2:])

        err = displacement_errors(
            flat(pred),
            flat(gt),
            flat(valid),
            None if probs is None else flat(probs),
            self.k,
            self.min_criterion,
            self.miss_criterion,
            self.miss_threshold,
        )
        ev = err.evaluated.view(r, s)
        zero = torch.zeros((), dtype=torch.float64, device=pred.device)
        self.ade_sum += torch.where(ev, err.min_ade.view(r, s).double(), zero).sum(1)
        self.fde_sum += torch.where(ev, err.min_fde.view(r, s).double(), zero).sum(1)
        self.miss_sum += err.miss.view(r, s).double().sum(1)
        self.count += ev.sum(1)
        self.excluded += (~ev).sum(1)

    def compute(self) -> dict[str, torch.Tensor]:
        if (self.count == 0).any():
            empty = torch.nonzero(self.count == 0).flatten().tolist()
            rank_zero_warn(
                f"RolloutDisplacementMetrics: no evaluated sample at rollout steps {empty}; their metrics are NaN "
                f"({int(self.excluded.sum())} samples were excluded for having no valid future step)"
            )
        n = self.count.double()
        return {"minADE": self.ade_sum / n, "minFDE": self.fde_sum / n, "MR": self.miss_sum / n}
