"""Outputs of a frozen predictor, kept per training sample so that later epochs skip its forward pass.

With ``system.freeze_predictor`` the predictor is fixed and runs in evaluation mode, so its output for a sample is
the same in every epoch; the head is all that trains. Caching it by the sample's ``source_id`` turns every epoch
after the first into head-only work (the predictor's forward pass is most of an epoch's cost). Each entry also
keeps the sample's ground truth, so an id that ever pointed at different data is caught instead of served.
"""

from __future__ import annotations

from typing import Callable, Optional

import torch

from retrospect.data.batch import RolloutBatch
from retrospect.models.base import Prediction


class StalePredictionCacheError(RuntimeError):
    """A cached sample id now carries different ground truth: ids are not unique or the data changed."""


class PredictionCache:
    def __init__(self) -> None:
        self.entries: dict[str, tuple[torch.Tensor, ...]] = {}

    def __len__(self) -> int:
        return len(self.entries)

    def lookup(self, batch: RolloutBatch) -> Optional[Prediction]:
        """The batch's prediction over its S*R step samples if every sample is cached, else None."""
        ids = batch.source_ids
        if not ids or any(i not in self.entries for i in ids):
            return None
        loc, scale, logits, truth = (torch.stack(parts).to(batch.target_future.device)
                                     for parts in zip(*(self.entries[i] for i in ids)))  # fmt: skip
        changed = [sid for sid, t, now in zip(ids, truth, batch.target_future) if not torch.equal(t, now)]
        if changed:
            bad = changed[0]
            raise StalePredictionCacheError(f"sample {bad!r} changed since its prediction was cached; "
                                            "sample ids must be unique within the training split")  # fmt: skip
        return Prediction(loc.flatten(0, 1), scale.flatten(0, 1), logits.flatten(0, 1), aux={})

    def store(self, batch: RolloutBatch, pred: Prediction) -> None:
        s, r = batch.num_scenarios, batch.num_steps
        loc, scale = pred.loc.detach().view(s, r, *pred.loc.shape[1:]), pred.scale.detach().view(s, r, *pred.scale.shape[1:])
        logits = pred.logits.detach().view(s, r, -1)
        for i, sid in enumerate(batch.source_ids):
            self.entries[sid] = (loc[i].cpu(), scale[i].cpu(), logits[i].cpu(), batch.target_future[i].cpu())

    def predict(self, batch: RolloutBatch, predictor: Callable[[RolloutBatch], Prediction]) -> Prediction:
        cached = self.lookup(batch)
        if cached is not None:
            return cached
        pred = predictor(batch)
        if batch.source_ids:
            self.store(batch, pred)
        return pred
