"""Outputs of a frozen predictor, kept per sample so that later epochs skip its forward pass.

With ``system.freeze_predictor`` the predictor is fixed and runs in evaluation mode, so its output for a sample is
the same in every epoch; the head is all that trains. Caching it by the sample's ``source_id`` turns every epoch
after the first into head-only work (the predictor's forward pass is most of an epoch's cost). Each entry also
keeps the sample's ground truth and a checksum of its agents' histories, so an id that ever pointed at other data
is caught instead of served: an error for the training split (ids must be unique), a recomputation for validation
(``strict=False``), whose inputs another agent dropout changes. The validation batches come in the same order and
composition every epoch, so a cached validation output is bitwise the one a new forward pass would compute; without
the cache validation was ~3/4 of a two-stage epoch (INTERACTION: ~100 s of ~130 s).

The cache is not saved in checkpoints (~56 MB for the 7,497 samples of experiment=sumo_retro, in every one). A
resumed run refills it with ``refill``, replaying the batches of the epochs before the checkpoint: a prediction
depends in its last bits on the batch it was computed in (padding to the batch's largest scene, kernel blocking), so
recomputing it in another epoch's batches would serve slightly different outputs than the uninterrupted run did, and
the head would diverge.
"""

from __future__ import annotations

from itertools import islice
from typing import Callable, Optional

import torch
from lightning.pytorch.utilities.seed import isolate_rng
from torch.utils.data import DataLoader

from retrospect.data.batch import RolloutBatch
from retrospect.models.base import Prediction


class StalePredictionCacheError(RuntimeError):
    """A cached sample id now carries different ground truth or agents: ids are not unique or the data changed."""


def agents_checksum(batch: RolloutBatch) -> torch.Tensor:
    """(S,) float64: each sample's agent histories summed, which a dropped or moved agent changes (compared with a
    tolerance: the sum's rounding depends on the batch's padding)."""
    return batch.agent_history.detach().flatten(1).double().sum(-1)


class PredictionCache:
    def __init__(self, strict: bool = True) -> None:
        self.strict = strict  # a sample that changed under its id: an error (True) or computed anew (False)
        self.entries: dict[str, tuple[torch.Tensor, ...]] = {}

    def __len__(self) -> int:
        return len(self.entries)

    def lookup(self, batch: RolloutBatch) -> Optional[Prediction]:
        """The batch's prediction over its S*R step samples if every sample is cached, else None."""
        ids = batch.source_ids
        if not ids or any(i not in self.entries for i in ids):
            return None
        loc, scale, logits, truth, agents = (torch.stack(parts).to(batch.target_future.device)
                                             for parts in zip(*(self.entries[i] for i in ids)))  # fmt: skip
        now = zip(batch.target_future, agents_checksum(batch))
        changed = [sid for sid, t, a, (t_now, a_now) in zip(ids, truth, agents, now)
                   if not (torch.equal(t, t_now) and torch.isclose(a, a_now, rtol=1e-9, atol=1e-9))]  # fmt: skip
        if changed and not self.strict:
            return None
        if changed:
            raise StalePredictionCacheError(f"sample {changed[0]!r} changed since its prediction was cached; "
                                            "sample ids must be unique within the training split")  # fmt: skip
        return Prediction(loc.flatten(0, 1), scale.flatten(0, 1), logits.flatten(0, 1), aux={})

    def store(self, batch: RolloutBatch, pred: Prediction) -> None:
        s, r = batch.num_scenarios, batch.num_steps
        loc, scale = pred.loc.detach().view(s, r, *pred.loc.shape[1:]), pred.scale.detach().view(s, r, *pred.scale.shape[1:])
        logits, agents = pred.logits.detach().view(s, r, -1), agents_checksum(batch)
        for i, sid in enumerate(batch.source_ids):
            self.entries[sid] = (loc[i].cpu(), scale[i].cpu(), logits[i].cpu(), batch.target_future[i].cpu(), agents[i].cpu())

    def predict(self, batch: RolloutBatch, compute: Callable[[], Prediction]) -> Prediction:
        """The batch's cached prediction, or ``compute()``'s (then cached)."""
        cached = self.lookup(batch)
        if cached is not None:
            return cached
        pred = compute()
        if batch.source_ids:
            self.store(batch, pred)
        return pred

    def refill(self, loader: DataLoader, epochs: int, batches_per_epoch: int,
               predictor: Callable[[RolloutBatch], Prediction]) -> None:  # fmt: skip
        """Fill the cache as training epochs ``0 .. epochs-1`` over ``loader`` filled it: the same batches in the same
        order (its sampler's ``set_epoch``), the first ``batches_per_epoch`` of each, stopping once every sample is
        cached. The generators are left as they were, so the resumed run draws what the uninterrupted one did."""
        sampler = loader.sampler
        replay = DataLoader(loader.dataset, batch_size=loader.batch_size, sampler=sampler, collate_fn=loader.collate_fn,
                            drop_last=loader.drop_last)  # fmt: skip
        epoch_before = getattr(sampler, "epoch", None)
        with isolate_rng():  # iterating a DataLoader draws a seed from the global generator
            for epoch in range(epochs):
                if len(self) >= len(loader.dataset):
                    break
                if hasattr(sampler, "set_epoch"):
                    sampler.set_epoch(epoch)
                for batch in islice(replay, batches_per_epoch):
                    self.predict(batch, lambda: predictor(batch))  # noqa: B023 - called at once
        if epoch_before is not None:
            sampler.set_epoch(epoch_before)
