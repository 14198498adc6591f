"""The ReduceLROnPlateau step of a checkpoint's own epoch, taken again on resume.

Lightning steps a plateau scheduler after the epoch's validation, once that epoch's checkpoints are written (other
schedulers step before validation): a checkpoint holds the plateau scheduler as it was before its epoch's step, and
a run resumed from it never takes that step, so its learning rate drifts from the uninterrupted run's (found on the
converged SUMO baseline: resumed after epoch 4, its learning rate fell an epoch late and epoch 6 ended at val minADE
1.148 instead of 1.052). This callback keeps, with each checkpoint, the monitored value and the scheduler's step
count before that step, and on resume takes the step the checkpoint missed. ``tests/test_resume.py`` checks it.
"""

from __future__ import annotations

import logging
from typing import Any

from lightning.pytorch.callbacks import Callback
from torch.optim.lr_scheduler import ReduceLROnPlateau

log = logging.getLogger(__name__)


class PlateauStepOnResume(Callback):
    """Per plateau scheduler (its index among the trainer's): the last validation's monitored value and the
    scheduler's ``last_epoch`` then; a resumed scheduler still at that count has not taken that step yet."""

    def __init__(self) -> None:
        self.pending: dict[int, dict[str, float]] = {}
        self.restored = False

    @staticmethod
    def _plateaus(trainer) -> list[tuple[int, Any]]:
        return [(i, c) for i, c in enumerate(trainer.lr_scheduler_configs) if isinstance(c.scheduler, ReduceLROnPlateau)]

    def on_validation_end(self, trainer, pl_module) -> None:  # before the checkpoints: Lightning runs those last
        if trainer.sanity_checking:
            return
        for i, config in self._plateaus(trainer):
            value = trainer.callback_metrics.get(config.monitor)
            if value is not None:
                self.pending[i] = {"value": float(value), "last_epoch": int(config.scheduler.last_epoch)}

    def state_dict(self) -> dict[str, Any]:
        return {"pending": dict(self.pending)}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.pending = {int(i): dict(p) for i, p in state_dict.get("pending", {}).items()}
        self.restored = True

    def on_train_start(self, trainer, pl_module) -> None:
        plateaus = self._plateaus(trainer)
        if not trainer.ckpt_path or not plateaus:
            return
        if not self.restored:
            log.warning("%s holds no plateau scheduler state (written before PlateauStepOnResume): the resumed learning "
                        "rate may fall an epoch late", trainer.ckpt_path)  # fmt: skip
            return
        for i, config in plateaus:
            step = self.pending.get(i)
            if step is not None and config.scheduler.last_epoch == step["last_epoch"]:
                config.scheduler.step(step["value"])
                log.info("resumed: ReduceLROnPlateau takes its step of the checkpoint's epoch (%s = %.6g)",
                         config.monitor, step["value"])  # fmt: skip
