"""An interrupted and resumed training equals the uninterrupted one bit for bit: the real command (``retrospect.train``
with ``ckpt_path=last``) on a tiny SUMO generation, LAformer (dropout and its latent ``z`` draw in training) and the
GRU predictor, one stage and two stages (frozen predictor, per-sample prediction cache).

Every run is interrupted in the middle of an epoch, where no checkpoint is written, and resumes from the last one,
written at the end of the previous epoch: Lightning can resume exactly only from there (a mid-epoch checkpoint would
replay the epoch's first batches, our data loader keeps no position within an epoch).
"""

from __future__ import annotations

import shutil
import sys
from contextlib import nullcontext
from pathlib import Path

import pytest
import torch
from lightning.pytorch.callbacks import Callback
from omegaconf import OmegaConf

import retrospect.train as train
from retrospect.tables.plan import Job
from retrospect.tables.runner import progress, validation_curve
from test_config import compose_train

TINY_SUMO = [
    "data.source.train_networks=1", "data.source.val_networks=1", "data.source.duration=40",
    "data.source.warmup=30", "data.source.network_size=[3,3]", "data.source.num_workers=1",
    "data.source.progress=false",
]  # fmt: skip
MODELS = {
    "gru": ["model=gru"],
    "laformer": ["model=laformer_nuscenes", "model.hidden_dim=16", "model.fusion_heads=2", "model.lane_heads=2"],
}
EPOCHS = 3
# 3 training batches of 8 per epoch; the learning rate changes every epoch, so the scheduler's state matters too
SMALL = ["experiment=quick", "head=ret_c", "B=3", "head.dim=16", "data.limit_train=24", "data.limit_val=16",
         "data.batch_size=8", "scheduler=step", "scheduler.step_size=1", f"trainer.max_epochs={EPOCHS}",
         "logger=none", "trainer.enable_progress_bar=false", "~callbacks.model_summary",
         "+trainer.enable_model_summary=false"]  # fmt: skip


class Interrupted(RuntimeError):
    pass


class InterruptAt(Callback):
    """Stops training with an exception before batch ``batch`` of epoch ``epoch``, as a killed job would."""

    def __init__(self, epoch: int, batch: int):
        self.epoch, self.batch = epoch, batch

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if trainer.current_epoch == self.epoch and batch_idx == self.batch:
            raise Interrupted(f"interrupted in epoch {self.epoch} before batch {self.batch}")


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("sumo_cache")


@pytest.fixture
def trained(cache_dir, monkeypatch):
    """``trained(run_dir, *overrides, interrupt=(epoch, batch))`` runs ``retrospect.train`` in this process and returns
    (its metrics record, its system)."""
    build_system, build_trainer = train.build_system, train.build_trainer

    def go(run_dir: Path, *overrides: str, interrupt: tuple[int, int] | None = None):
        cfg = compose_train([*SMALL, f"paths.cache_dir={cache_dir}", *TINY_SUMO, *overrides])
        OmegaConf.set_struct(cfg, False)
        cfg.paths.output_dir = str(run_dir)
        built = []
        monkeypatch.setattr(train, "build_system", lambda c: built.append(build_system(c)) or built[-1])
        if interrupt:
            def interrupted_trainer(c, out):
                trainer = build_trainer(c, out)
                trainer.callbacks.insert(0, InterruptAt(*interrupt))
                return trainer

            monkeypatch.setattr(train, "build_trainer", interrupted_trainer)
        try:
            with pytest.raises(Interrupted) if interrupt else nullcontext():
                record = train.run(cfg)
        finally:
            monkeypatch.setattr(train, "build_trainer", build_trainer)
        return (None if interrupt else record), built[0]

    return go


def last_checkpoint(run_dir: Path) -> dict:
    # weights_only: the unpickler Lightning and torch use by default must accept every resumed checkpoint
    return torch.load(run_dir / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)


def differences(a, b, where: str = "") -> list[str]:
    """Paths at which two checkpoint parts differ (tensors compared exactly)."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        same = isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
        return [] if same else [where]
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f"{where} keys {sorted(map(str, a.keys() ^ b.keys()))}"]
        return [d for k in a for d in differences(a[k], b[k], f"{where}/{k}")]
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{where} length"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{where}[{i}]")]
    return [] if a == b else [where]


def assert_same_training(full_dir: Path, resumed_dir: Path, full_record: dict, resumed_record: dict) -> None:
    full, resumed = last_checkpoint(full_dir), last_checkpoint(resumed_dir)
    assert (full["epoch"], full["global_step"]) == (resumed["epoch"], resumed["global_step"]) == (EPOCHS - 1, 3 * EPOCHS)
    for part in ("state_dict", "optimizer_states", "lr_schedulers"):
        assert not differences(full[part], resumed[part]), f"{part} differs after resume"
    rng = "RngStateCheckpoint"  # the generators after the last epoch: the runs drew exactly the same numbers
    assert not differences(full["callbacks"][rng], resumed["callbacks"][rng])
    best = next(k for k in full["callbacks"] if k.startswith("ModelCheckpoint"))
    assert full["callbacks"][best]["best_model_score"] == resumed["callbacks"][best]["best_model_score"]
    for m in ("minADE", "minFDE", "MR"):  # validation of the best checkpoint, per rollout step
        assert full_record[m] == resumed_record[m], m
    assert Path(full_record["checkpoint"]).name == Path(resumed_record["checkpoint"]).name


@pytest.mark.parametrize("model", ["gru", "laformer"])
def test_interrupted_one_stage_run_resumes_bit_for_bit(model, trained, tmp_path):
    full_record, _ = trained(tmp_path / "full", *MODELS[model])
    trained(tmp_path / "resumed", *MODELS[model], interrupt=(1, 1))
    assert last_checkpoint(tmp_path / "resumed")["epoch"] == 0  # the end of the last whole epoch
    resumed_record, _ = trained(tmp_path / "resumed", *MODELS[model], "ckpt_path=last")
    assert_same_training(tmp_path / "full", tmp_path / "resumed", full_record, resumed_record)
    if model == "laformer":  # it draws in training: without its generators in the checkpoint the resume diverges
        no_rng = [*MODELS[model], "~callbacks.rng_state"]
        trained(tmp_path / "no_rng", *no_rng, interrupt=(1, 1))
        trained(tmp_path / "no_rng", *no_rng, "ckpt_path=last")
        full, drifted = last_checkpoint(tmp_path / "full"), last_checkpoint(tmp_path / "no_rng")
        assert differences(full["state_dict"], drifted["state_dict"])


@pytest.mark.parametrize("callbacks", ["default", "converge"])  # converge adds the ladder's every-epoch checkpoints
def test_an_epoch_that_does_not_improve_is_still_the_one_a_resume_continues_from(callbacks, trained, tmp_path):
    """With lr=0 no epoch after the first improves val/minADE, so the best checkpoint stays epoch 0's: last.ckpt must
    still move on every epoch (a monitoring ModelCheckpoint's save_last copy does not), or a resume repeats epochs."""
    still = [*MODELS["gru"], "optimizer.lr=0", f"callbacks={callbacks}"]
    trained(tmp_path / "still", *still, interrupt=(2, 1))
    assert last_checkpoint(tmp_path / "still")["epoch"] == 1
    files = sorted(p.name for p in (tmp_path / "still" / "checkpoints").glob("*.ckpt"))
    assert files == ["epoch000.ckpt", "last.ckpt"]
    assert progress(Job("train", tmp_path.name, "still"), tmp_path.parent) == "resumes after epoch 2"  # stage=status
    record, _ = trained(tmp_path / "still", *still, "ckpt_path=last")
    assert (last_checkpoint(tmp_path / "still")["epoch"], Path(record["checkpoint"]).name) == (EPOCHS - 1, "epoch000.ckpt")


def test_a_resumed_plateau_scheduler_takes_the_step_of_its_checkpoints_epoch(trained, tmp_path, monkeypatch):
    """ReduceLROnPlateau steps after the epoch's checkpoint is written: without PlateauStepOnResume a resumed run
    skips that step and its learning rate falls an epoch late (the converged baselines' schedule)."""
    monkeypatch.setattr(sys.modules[__name__], "SMALL", [o for o in SMALL if not o.startswith("scheduler")])
    plateau = [*MODELS["gru"], "scheduler=plateau", "scheduler.threshold=0.9"]  # every epoch a plateau: lr falls
    full_record, _ = trained(tmp_path / "full", *plateau)
    # the first step sets the best value, each later one reduces; the last epoch's step comes after its checkpoint
    assert last_checkpoint(tmp_path / "full")["lr_schedulers"][0]["_last_lr"] == [pytest.approx(1e-3 * 0.3 ** (EPOCHS - 2))]
    trained(tmp_path / "resumed", *plateau, interrupt=(1, 1))
    resumed_record, _ = trained(tmp_path / "resumed", *plateau, "ckpt_path=last")
    assert_same_training(tmp_path / "full", tmp_path / "resumed", full_record, resumed_record)
    without = [*plateau, "~callbacks.plateau_resume"]
    trained(tmp_path / "late", *without, interrupt=(1, 1))
    trained(tmp_path / "late", *without, "ckpt_path=last")
    assert last_checkpoint(tmp_path / "late")["lr_schedulers"][0]["_last_lr"] == [pytest.approx(1e-3 * 0.3 ** (EPOCHS - 3))]


@pytest.mark.parametrize("model", ["gru", "laformer"])
def test_interrupted_two_stage_run_resumes_bit_for_bit_without_the_baseline(model, trained, tmp_path):
    trained(tmp_path / "baseline", *MODELS[model], "head=none", "trainer.max_epochs=1")
    baseline = tmp_path / "baseline" / "checkpoints" / "last.ckpt"
    stage2 = [*MODELS[model], "system.freeze_predictor=true", f"system.predictor_checkpoint={baseline}"]
    full_record, full = trained(tmp_path / "full", *stage2)
    trained(tmp_path / "resumed", *stage2, interrupt=(1, 1))
    shutil.rmtree(tmp_path / "baseline")  # the resumed checkpoint holds the predictor: the baseline is not read
    resumed_record, resumed = trained(tmp_path / "resumed", *stage2, "ckpt_path=last")
    assert_same_training(tmp_path / "full", tmp_path / "resumed", full_record, resumed_record)
    # the cache is not in the checkpoint: the resumed run refilled it with exactly the outputs the full run served
    assert len(resumed.prediction_cache) == len(full.prediction_cache) == 24
    for sid, entry in full.prediction_cache.entries.items():
        assert not differences(entry, resumed.prediction_cache.entries[sid]), f"cached prediction of {sid} differs"


def test_resumed_run_keeps_its_validation_curve(trained, tmp_path):
    """Lightning's CSVLogger deletes metrics.csv when it starts: the resumed run must still have every epoch's
    validation row, equal to the uninterrupted run's (the tables' convergence curves are read from it)."""

    csv_log = [*MODELS["gru"], "logger=csv"]
    trained(tmp_path / "full", *csv_log)
    trained(tmp_path / "resumed", *csv_log, interrupt=(1, 1))
    # what `stage=status` says of it: how far it got (the tables' job of that run directory)
    job = Job("train", tmp_path.name, "resumed")
    val = validation_curve(tmp_path / "full")["val/minADE"][0]
    assert progress(job, tmp_path.parent) == f"resumes after epoch 1, val/minADE {val:.3f}"
    assert progress(Job("eval", tmp_path.name, "resumed"), tmp_path.parent) == ""
    trained(tmp_path / "resumed", *csv_log, "ckpt_path=last")
    assert (tmp_path / "resumed" / "csv" / "metrics.0.csv").is_file()  # the part before the interruption, kept
    full, resumed = validation_curve(tmp_path / "full"), validation_curve(tmp_path / "resumed")
    assert list(resumed["epoch"]) == list(range(EPOCHS))
    assert resumed["val/minADE"].tolist() == full["val/minADE"].tolist()
