"""The LightningModule: a predictor run once over all S*R step samples, then a retrospection head step by step.

The predictor's inputs never depend on earlier predictions, so it runs in one batched pass; only the (small) head
is sequential over the R rollout steps, filling the error buffer as it goes. That keeps closed-loop training close
to the cost of open-loop training on the same data.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from math import ceil, inf
from typing import Any, Optional

import lightning as L
import numpy as np
import torch
from hydra.utils import instantiate

from retrospect.data.batch import RolloutBatch
from retrospect.errors import NothingToTrainError
from retrospect.heads.base import build_head
from retrospect.heads.buffer import BufferView, ErrorBuffer
from retrospect.metrics.displacement import RolloutDisplacementMetrics, displacement_errors
from retrospect.models.base import Prediction, Predictor, StepInputs
from retrospect.systems.prediction_cache import PredictionCache
from retrospect.utils.checkpoints import checkpoint_epochs, load_predictor_weights

log = logging.getLogger(__name__)

METRIC_NAMES = ("minADE", "minFDE", "MR")


def metric_key(stage: str, name: str, step: Optional[int] = None) -> str:
    """The one place metric names are defined: ``val/minADE`` (final rollout step), ``val/minADE/step3``."""
    return f"{stage}/{name}" if step is None else f"{stage}/{name}/step{step}"


def detached(pred: Prediction) -> Prediction:
    """``pred`` cut from the graph (its aux tensors too)."""
    aux = {k: v.detach() if isinstance(v, torch.Tensor) else v for k, v in pred.aux.items()}
    return replace(pred, loc=pred.loc.detach(), scale=pred.scale.detach(), logits=pred.logits.detach(), aux=aux)


class ClosedLoopSystem(L.LightningModule):
    """Closed-loop training of ``model`` with a retrospection ``head`` (None = the closed-loop baseline).

    All arguments are plain data (dicts from the Hydra config), saved as hyperparameters, so
    ``ClosedLoopSystem.load_from_checkpoint(path)`` rebuilds the module with no extra arguments. The system owns
    the shapes: the buffer length B (``buffer_size``) is its own, K and T_f are its predictor's (``num_modes``,
    ``future_len``), and it builds the head (a partial) with them. Checkpoints written before held ``num_modes`` and
    ``future_len`` arguments too (equal to the predictor's); Lightning drops arguments ``__init__`` does not take.
    """

    def __init__(
        self,
        model: dict,
        head: Optional[dict],
        buffer_size: int,
        num_steps: int,
        optimizer: dict,
        scheduler: Optional[dict],
        metrics: dict,
        buffer: dict,
        head_loss_weight: float = 1.0,
        head_trains_predictor: bool = True,
        predictor_checkpoint: Optional[str] = None,
        freeze_predictor: bool = False,
        figure_every_n_epochs: int = 5,
        data_name: str = "",
        data_config: Optional[dict] = None,
    ):
        super().__init__()
        self.save_hyperparameters()
        self.predictor: Predictor = instantiate(model)
        self.buffer_size = buffer_size
        self.head = (build_head(head, future_len=self.future_len, buffer_size=buffer_size, num_modes=self.num_modes)
                     if head and head.get("_target_") else None)  # fmt: skip
        # False: the head's loss stops at the prediction, so the predictor trains exactly as in the baseline
        self.head_trains_predictor = head_trains_predictor
        # two-stage recipe: a trained baseline's predictor (predictor_checkpoint), kept fixed, under a head that
        # alone trains; the baseline it is compared with is then exactly the same predictor
        self.freeze_predictor = freeze_predictor
        if freeze_predictor:
            if self.head is None:
                raise ValueError("system.freeze_predictor=true with head=none leaves nothing to train; pick a head")
            # a predictor without parameters (models/physics.py) has no checkpoint to come from
            if not predictor_checkpoint and any(True for _ in self.predictor.parameters()):
                raise ValueError("system.freeze_predictor=true needs system.predictor_checkpoint=<baseline run>/"
                                 "checkpoints/last.ckpt (train one with experiment=sumo_main head=none)")  # fmt: skip
            self.predictor.requires_grad_(False).eval()
        self.prediction_cache = PredictionCache()  # training samples' outputs of a frozen predictor (not saved)
        self.validation_cache = PredictionCache(strict=False)  # the same for validation (not for test: eval.py)
        self.store_prediction = buffer.get("store", "most_likely")
        self.detach_buffer = bool(buffer.get("detach", True))
        if self.store_prediction not in ("most_likely", "best"):
            raise ValueError(f"buffer.store must be 'most_likely' or 'best', got {self.store_prediction!r}")
        self.metric_conventions = dict(metrics)
        self.val_metrics = RolloutDisplacementMetrics(num_steps=num_steps, k=self.num_modes, **metrics)
        self.test_metrics = RolloutDisplacementMetrics(num_steps=num_steps, k=self.num_modes, **metrics)
        self.results: dict[str, dict[str, list[float]]] = {}
        # per evaluated scenario: its source id and minADE at every step, for paired bootstrap intervals
        self.per_scenario: dict[str, dict[str, list]] = {}
        # epochs the predictor has trained (its own, or those of the frozen baseline it came from): the training
        # budget the tables put the retrospection gain against; saved in the checkpoint
        self.predictor_epochs: Optional[int] = None
        self.warm_start_epochs = 0  # epochs the predictor had trained before this run (a warm start from a checkpoint)
        # diagnostic (eval.blank_buffer): the head sees an empty buffer at every step, so what remains of its gain
        # over the baseline is refinement of the current prediction, not retrospection
        self.blank_buffer = False

    @property
    def num_modes(self) -> int:
        """K, the predictor's."""
        return self.predictor.num_modes

    @property
    def future_len(self) -> int:
        """T_f, the predictor's."""
        return self.predictor.future_len

    @property
    def head_name(self) -> str:
        return (self.hparams.head or {}).get("name", "none")

    def load_predictor_checkpoint(self) -> None:
        """The predictor's weights from ``predictor_checkpoint``, the baseline's run."""
        load_predictor_weights(self.predictor, self.hparams.predictor_checkpoint, self.hparams.model)
        epochs = checkpoint_epochs(self.hparams.predictor_checkpoint)
        if self.freeze_predictor:
            self.predictor_epochs = epochs
        else:  # a warm start: the predictor trains on, its epochs count on from the checkpoint's
            self.warm_start_epochs = epochs or 0

    def setup(self, stage: str) -> None:
        # before the optimizer is built (torch refuses an empty parameter list with a less helpful message)
        if stage == "fit" and not any(p.requires_grad for p in self.parameters()):
            raise NothingToTrainError(
                f"model {self.hparams.model.get('_target_')} has no parameters and head=none: there is nothing to "
                "train. Evaluate it (python -m retrospect.eval model=<name> K=<its modes>), or train a head on it "
                "(head=ret_c system.freeze_predictor=true)"
            )

    def on_fit_start(self) -> None:
        # here, not in setup(): only after setup is it known whether fit resumes from a checkpoint, which holds the
        # predictor already (a resumed run then needs no baseline file); load_from_checkpoint never calls it
        if self.hparams.predictor_checkpoint and not self.trainer.ckpt_path:
            self.load_predictor_checkpoint()

    def on_train_start(self) -> None:
        # a resumed two-stage run: the frozen predictor's outputs of the epochs before the checkpoint, computed in
        # the very batches the uninterrupted run computed them in, so the head sees bitwise the same inputs
        trainer = self.trainer
        if self.freeze_predictor and trainer.ckpt_path and trainer.global_step and trainer.num_training_batches < inf:
            steps_per_epoch = ceil(trainer.num_training_batches / trainer.accumulate_grad_batches)
            epochs = ceil(trainer.global_step / steps_per_epoch)  # those begun before the checkpoint
            log.info("resumed with a frozen predictor: refilling its cache from %d epoch(s) of batches", epochs)
            with torch.no_grad():
                self.prediction_cache.refill(trainer.train_dataloader, epochs, trainer.num_training_batches,
                                             lambda b: self.predictor(StepInputs.from_batch(b.to(self.device))))  # fmt: skip

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        if not self.freeze_predictor:  # the predictor trains with the system: its epochs are this run's
            self.predictor_epochs = self.warm_start_epochs + checkpoint["epoch"] + 1
        checkpoint["predictor_epochs"] = self.predictor_epochs
        checkpoint["warm_start_epochs"] = self.warm_start_epochs

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.predictor_epochs = checkpoint.get("predictor_epochs")
        self.warm_start_epochs = checkpoint.get("warm_start_epochs", 0)

    def train(self, mode: bool = True) -> "ClosedLoopSystem":
        super().train(mode)
        if self.freeze_predictor:
            self.predictor.eval()  # a frozen predictor always behaves as at evaluation (e.g. no dropout)
        return self

    # ---- the rollout -------------------------------------------------------------------------------------------
    def rollout(self, batch: RolloutBatch, inputs: Optional[StepInputs] = None
                ) -> tuple[Prediction, torch.Tensor, list[BufferView]]:  # fmt: skip
        """-> (raw prediction over S*R samples, final loc (S, R, K, F, 2), the buffer views the head saw);
        ``inputs``: the batch's ``StepInputs`` where the caller has them already (``losses``)."""
        s, r = batch.num_scenarios, batch.num_steps
        inputs = StepInputs.from_batch(batch) if inputs is None else inputs
        if self.freeze_predictor:
            with torch.no_grad():
                cache = self.frozen_output_cache()
                pred = self.predictor(inputs) if cache is None else cache.predict(batch, lambda: self.predictor(inputs))
        else:
            pred = self.predictor(inputs)
        k, f = pred.loc.shape[1:3]
        loc = pred.loc.view(s, r, k, f, 2)
        if self.head is None:
            return pred, loc, []
        if not self.head_trains_predictor:
            loc = loc.detach()
        probs = pred.probs.view(s, r, k).detach()
        buffer = ErrorBuffer(self.buffer_size, batch.transforms, batch.stride)
        outs, views = [], []
        rows = torch.arange(s, device=loc.device)
        for step in range(r):
            if step and not self.blank_buffer:
                view = buffer.view(step)
            else:
                view = ErrorBuffer.empty_view(s, self.buffer_size, f, loc.device, loc.dtype)
            out = loc[:, step] + self.head(loc[:, step], view)
            outs.append(out)
            views.append(view)
            if self.store_prediction == "most_likely":
                chosen = probs[:, step].argmax(-1)
            else:  # the mode closest to the truth: an oracle choice, only meaningful as an ablation
                err = (out - batch.target_future[:, step, None]).norm(dim=-1).mean(-1)
                chosen = err.argmin(-1)
            stored = out[rows, chosen]
            buffer.push(stored.detach() if self.detach_buffer else stored,
                        batch.target_future[:, step], batch.target_future_valid[:, step])  # fmt: skip
        return pred, torch.stack(outs, 1), views

    def frozen_output_cache(self) -> Optional[PredictionCache]:
        """Where a frozen predictor's outputs are kept: training samples, and validation samples within a trainer's
        fit or validate (the same batches every epoch); none for testing (one pass) or outside a trainer."""
        if self.training:
            return self.prediction_cache
        trainer = self._trainer
        return self.validation_cache if trainer is not None and (trainer.validating or trainer.sanity_checking) else None

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        return self.rollout(batch)[1]

    def losses(self, batch: RolloutBatch) -> tuple[dict[str, torch.Tensor], Prediction, torch.Tensor, list[BufferView]]:
        """-> (named losses incl. "total", raw prediction, final loc (S, R, K, F, 2), the buffer views per step)."""
        inputs = StepInputs.from_batch(batch)
        pred, final, views = self.rollout(batch, inputs)
        if self.freeze_predictor:  # nothing of the predictor trains: its loss would only cost time
            losses, total = {}, torch.zeros((), device=final.device)
        else:
            losses = {f"model/{k}": v for k, v in self.predictor.loss(pred, inputs).items()}
            total = losses["model/total"]
        if self.head is not None:
            # the corrected output is scored as the predictor scores its own (Predictor.output_loss)
            scored = pred
            if not self.head_trains_predictor or self.freeze_predictor:  # the head's loss stops at the head
                scored = detached(pred)
            parts = self.predictor.output_loss(final.flatten(0, 1), scored, inputs)
            head_total = parts.pop("total")
            losses.update({f"head/{k}": v for k, v in parts.items()})
            total = total + self.hparams.head_loss_weight * head_total
        losses["total"] = total
        return losses, pred, final, views

    # ---- lightning hooks ---------------------------------------------------------------------------------------
    def training_step(self, batch: RolloutBatch, batch_idx: int) -> torch.Tensor:
        losses, *_ = self.losses(batch)
        # sync_dist: under DDP the logged losses are the mean over the ranks (a no-op in one process)
        self.log_dict({f"train/{k}": v for k, v in losses.items()}, batch_size=batch.num_scenarios,
                      prog_bar=False, on_step=True, on_epoch=True, sync_dist=True)  # fmt: skip
        self.log("train/loss", losses["total"], prog_bar=True, batch_size=batch.num_scenarios, sync_dist=True)
        return losses["total"]

    def _eval_step(self, batch: RolloutBatch, stage: str, metrics: RolloutDisplacementMetrics):
        losses, pred, final, views = self.losses(batch)
        s, r = batch.num_scenarios, batch.num_steps
        probs = pred.probs.view(s, r, -1)
        metrics.update(final, probs, batch.target_future, batch.target_future_valid)
        self._keep_per_scenario(stage, batch, final, probs)
        self.log(f"{stage}/loss", losses["total"], batch_size=s, prog_bar=stage == "val", sync_dist=True)
        return final, probs, views

    def validation_step(self, batch: RolloutBatch, batch_idx: int) -> None:
        final, probs, views = self._eval_step(batch, "val", self.val_metrics)
        if batch_idx == 0:  # kept for the figure: scenario 0's rollout with what its buffer held at each step
            past = [(v.predictions[0].cpu(), v.measured[0].cpu()) for v in views]
            self._first_val_batch = (batch.to("cpu"), final.detach().cpu(), probs.detach().cpu(), past or None)

    def test_step(self, batch: RolloutBatch, batch_idx: int) -> None:
        self._eval_step(batch, "test", self.test_metrics)

    def _keep_per_scenario(self, stage: str, batch: RolloutBatch, final: torch.Tensor, probs: torch.Tensor) -> None:
        s, r = batch.num_scenarios, batch.num_steps
        c = self.metric_conventions
        err = displacement_errors(final.detach().flatten(0, 1), batch.target_future.flatten(0, 1),
                                  batch.target_future_valid.flatten(0, 1), probs.detach().flatten(0, 1),
                                  self.num_modes, c["min_criterion"], c["miss_criterion"], c["miss_threshold"])  # fmt: skip
        kept = self.per_scenario.setdefault(stage, {"source_ids": [], "minADE": []})
        kept["source_ids"].extend(batch.source_ids)
        kept["minADE"].append(err.min_ade.view(s, r).cpu())

    def _gather_per_scenario(self, stage: str) -> None:
        """Under DDP each rank kept only the scenarios of its shard: gather all of them, on every rank, in the data
        set's order (by the indices each rank's sampler drew), so per_scenario.npz does not depend on the number of
        processes. The metrics need no such step: torchmetrics sums their states across ranks."""
        if self.trainer.world_size == 1:
            return
        kept = self.per_scenario.get(stage, {"source_ids": [], "minADE": []})  # a rank may have had no batch
        rows = torch.cat(kept["minADE"]) if kept["minADE"] else torch.zeros(0, self.hparams.num_steps)
        loader = self.trainer.val_dataloaders if stage == "val" else self.trainer.test_dataloaders
        indices = list(loader.sampler)[: len(rows)]  # batches come in the sampler's order; limit_*_batches cuts the tail
        shards: list = [None] * self.trainer.world_size
        torch.distributed.all_gather_object(shards, (indices, list(kept["source_ids"]), rows))
        order = np.concatenate([np.asarray(idx, dtype=np.int64) for idx, _, _ in shards])
        ids = [i for _, shard_ids, _ in shards for i in shard_ids]
        # sorted data set indices, each once (a padding sampler's duplicates are dropped)
        _, first = np.unique(order, return_index=True)
        self.per_scenario[stage] = {"source_ids": [ids[i] for i in first],
                                    "minADE": [torch.cat([r for _, _, r in shards])[torch.from_numpy(first)]]}  # fmt: skip

    def _log_metrics(self, stage: str, metrics: RolloutDisplacementMetrics) -> None:
        values = metrics.compute()
        metrics.reset()
        result = {}
        for name in METRIC_NAMES:
            per_step = values[name].reshape(-1)  # torchmetrics squeezes a one-element result (R=1) to 0-d
            result[name] = [float(v) for v in per_step]
            # the values are already the same on every rank (synced sums); sync_dist keeps Lightning's logs consistent
            self.log(metric_key(stage, name), per_step[-1], prog_bar=name == "minADE", sync_dist=True)
            self.log(metric_key(stage, name + "_mean"), per_step.mean(), sync_dist=True)
            for i, v in enumerate(per_step, start=1):
                self.log(metric_key(stage, name, i), v, sync_dist=True)
        self.results[stage] = result

    def on_validation_epoch_start(self) -> None:
        self.per_scenario.pop("val", None)

    def on_test_epoch_start(self) -> None:
        self.per_scenario.pop("test", None)

    def on_validation_epoch_end(self) -> None:
        self._log_metrics("val", self.val_metrics)
        self._gather_per_scenario("val")
        every = self.hparams.figure_every_n_epochs
        if every and (self.current_epoch % every == 0) and hasattr(self, "_first_val_batch"):
            self._log_figure()

    def on_test_epoch_end(self) -> None:
        self._log_metrics("test", self.test_metrics)
        self._gather_per_scenario("test")

    def _log_figure(self) -> None:
        writers = [lg.experiment for lg in self.trainer.loggers if hasattr(lg.experiment, "add_figure")]
        if not writers or self.trainer.sanity_checking or not self.trainer.is_global_zero:  # one figure, by rank 0
            return
        experiment = writers[0]
        from retrospect.viz.plots import plot_predictions

        # buffer_errors: per step the measured past predictions the buffer held (its pred_x, pred_y columns)
        batch, final, probs, buffer_errors = self._first_val_batch
        fig = plot_predictions(batch, final, probs, 0, buffer_errors)
        experiment.add_figure("val/predictions", fig, global_step=self.global_step)

    def configure_optimizers(self) -> Any:
        # both come from the config as partials (conf/optimizer/, conf/scheduler/): swapping them edits no code
        trainable = [p for p in self.parameters() if p.requires_grad]
        optimizer = instantiate(self.hparams.optimizer)(trainable)
        if not self.hparams.scheduler:
            return optimizer
        scheduler = instantiate(self.hparams.scheduler)(optimizer)
        # monitor: read by metric-driven schedulers (ReduceLROnPlateau), ignored by the others
        return {"optimizer": optimizer,
                "lr_scheduler": {"scheduler": scheduler, "interval": "epoch", "monitor": metric_key("val", "minADE")}}
