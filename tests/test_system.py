"""The closed-loop LightningModule: end-to-end training, leak-free rollout, resume parity, checkpoint loading."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import pytest
import torch
from lightning.pytorch.callbacks import ModelCheckpoint

from retrospect.data.datamodule import RolloutDataModule
from retrospect.systems.closed_loop import ClosedLoopSystem
from retrospect.train import build_system
from synthetic import SyntheticSource
from test_config import compose_train

STEPS = 5


def datamodule(tmp_path, **kw) -> RolloutDataModule:
    args = dict(name="synthetic", dt=0.5, history=4, future=12, steps=STEPS, source=SyntheticSource(),
                cache_dir=str(tmp_path / "cache"), batch_size=8, eval_batch_size=16, max_lanes=20)  # fmt: skip
    args.update(kw)
    return RolloutDataModule(**args)


def system(head: str, model: str = "gru", **overrides) -> ClosedLoopSystem:
    extra = [f"{k}={v}" for k, v in overrides.items()]
    cfg = compose_train([f"model={model}", f"head={head}", "B=3", "data.history=4", "data.future=12",
                         f"data.steps={STEPS}", "head.dim=32", *extra])  # fmt: skip
    return build_system(cfg)


def trainer(tmp_path, **kw) -> L.Trainer:
    args = dict(max_epochs=1, limit_train_batches=3, limit_val_batches=2, logger=False, enable_checkpointing=False,
                enable_progress_bar=False, enable_model_summary=False, accelerator="cpu", num_sanity_val_steps=0,
                default_root_dir=str(tmp_path))  # fmt: skip
    args.update(kw)
    return L.Trainer(**args)


def trained_baseline(tmp_path, **trainer_kw) -> tuple[RolloutDataModule, Path]:
    """A head=none GRU baseline trained briefly (seed 0): its datamodule and last checkpoint, for two-stage tests."""
    L.seed_everything(0)
    dm = datamodule(tmp_path)
    keep = ModelCheckpoint(dirpath=tmp_path / "ckpt", save_last=True)
    trainer(tmp_path / "stage1", enable_checkpointing=True, callbacks=[keep], **trainer_kw).fit(system("none"), datamodule=dm)
    return dm, tmp_path / "ckpt" / "last.ckpt"


@pytest.mark.parametrize("head", ["none", "ret_s", "ret_c"])
def test_short_training_run_end_to_end(head, tmp_path):
    L.seed_everything(0)
    dm = datamodule(tmp_path)
    sys_ = system(head)
    before = {k: v.clone() for k, v in sys_.state_dict().items()}
    trainer(tmp_path).fit(sys_, datamodule=dm)
    res = sys_.results["val"]
    assert set(res) == {"minADE", "minFDE", "MR"} and all(len(v) == STEPS for v in res.values())
    assert all(torch.isfinite(torch.tensor(v)).all() for v in res.values())
    assert 0 <= min(res["MR"]) and max(res["MR"]) <= 1
    changed = [k for k, v in sys_.state_dict().items() if not torch.equal(v, before[k])]
    assert any(k.startswith("predictor.") for k in changed)
    if head != "none":
        assert any(k.startswith("head.") for k in changed)


def test_rollout_never_sees_unmeasured_ground_truth(tmp_path):
    dm = datamodule(tmp_path)
    dm.setup()
    batch = next(iter(dm.val_dataloader()))
    sys_ = system("ret_c").eval()
    torch.nn.init.normal_(sys_.head.out.weight, std=0.1)  # a trained-looking head, so a leak would show
    with torch.no_grad():
        base = sys_(batch)
        for step in range(STEPS):
            tampered = batch.target_future.clone()
            for q in range(step):
                tampered[:, q, (step - q) * batch.stride :] += 50.0
            tampered[:, step:] += 50.0
            batch_t = type(batch)(**{**batch.__dict__, "target_future": tampered})
            out = sys_(batch_t)
            torch.testing.assert_close(out[:, : step + 1], base[:, : step + 1])
            if step + 1 < STEPS:  # measured points do change later steps
                assert not torch.allclose(out[:, step + 1 :], base[:, step + 1 :])


def test_resume_reproduces_an_uninterrupted_run(tmp_path):
    def run(dirname: str, epochs: int, ckpt: str | None = None) -> ClosedLoopSystem:
        L.seed_everything(0)
        sys_ = system("ret_s")
        cb = ModelCheckpoint(dirpath=str(tmp_path / dirname), save_last=True)
        trainer(tmp_path / dirname, max_epochs=epochs, limit_train_batches=4, enable_checkpointing=True,
                callbacks=[cb]).fit(sys_, datamodule=datamodule(tmp_path), ckpt_path=ckpt)  # fmt: skip
        return sys_

    full = run("full", 3)
    run("part", 2)
    resumed = run("resumed", 3, ckpt=str(tmp_path / "part" / "last.ckpt"))
    for (k, a), b in zip(full.state_dict().items(), resumed.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=f"{k} differs after resume")
    assert full.results["val"] == resumed.results["val"]
    # a checkpoint alone rebuilds the module
    loaded = ClosedLoopSystem.load_from_checkpoint(str(tmp_path / "full" / "last.ckpt"))
    assert loaded.head_name == "ret_s" and loaded.buffer_size == 3
    for a, b in zip(full.state_dict().values(), loaded.state_dict().values()):
        torch.testing.assert_close(a, b)


def test_head_none_is_the_open_loop_model(tmp_path):
    dm = datamodule(tmp_path)
    dm.setup()
    batch = next(iter(dm.val_dataloader()))
    sys_ = system("none").eval()
    with torch.no_grad():
        pred, final, views = sys_.rollout(batch)
    s, r = batch.num_scenarios, batch.num_steps
    torch.testing.assert_close(final, pred.loc.view(s, r, *pred.loc.shape[1:]))
    assert views == []


def test_head_loss_can_be_kept_from_the_predictor(tmp_path):
    dm = datamodule(tmp_path)
    dm.setup()
    batch = next(iter(dm.train_dataloader()))
    sys_ = system("ret_c", **{"system.head_trains_predictor": "false"})
    torch.nn.init.normal_(sys_.head.out.weight, std=0.1)
    losses, pred, *_ = sys_.losses(batch)
    grads = torch.autograd.grad(losses["total"], list(sys_.predictor.parameters()), allow_unused=True)
    from retrospect.models.base import StepInputs

    own = sys_.predictor.loss(sys_.predictor(StepInputs.from_batch(batch)), StepInputs.from_batch(batch))["total"]
    ref = torch.autograd.grad(own, list(sys_.predictor.parameters()), allow_unused=True)
    for g, r in zip(grads, ref):
        if r is not None:
            torch.testing.assert_close(g, r)
    assert losses["head/reg"].requires_grad  # the head itself still learns


def test_datamodule_rebuilds_a_corrupt_cache(tmp_path):
    dm = datamodule(tmp_path)
    dm.prepare_data()
    split_dir = dm.split_dir("train")
    n = len(dm.load_or_build("train"))
    (split_dir / "tracks.npy").write_bytes(b"\x93NUMPY truncated")
    (dm.split_dir("val") / "manifest.json").unlink()  # and a missing file in the other split
    fresh = datamodule(tmp_path)
    fresh.prepare_data()
    fresh.setup()
    assert len(fresh.stores["train"]) == n and len(fresh.stores["val"]) > 0
    assert fresh.stores["train"][0].tracks.shape[1] == fresh.spec.window


def test_two_stage_head_trains_on_a_frozen_baseline_predictor(tmp_path):
    dm, ckpt = trained_baseline(tmp_path)
    baseline = ClosedLoopSystem.load_from_checkpoint(str(ckpt), map_location="cpu")
    stage2 = system("ret_c", **{"system.freeze_predictor": "true", "system.predictor_checkpoint": f"'{ckpt}'"})
    head_before = {k: v.clone() for k, v in stage2.head.state_dict().items()}
    trainer(tmp_path / "stage2").fit(stage2, datamodule=dm)
    # the predictor is exactly the baseline's, untouched by training; only the head moved
    for k, v in baseline.predictor.state_dict().items():
        torch.testing.assert_close(stage2.predictor.state_dict()[k], v, rtol=0, atol=0)
    assert any(not torch.equal(v, head_before[k]) for k, v in stage2.head.state_dict().items())
    assert not stage2.predictor.training and stage2.head.training  # frozen predictor stays in eval mode
    assert all(not p.requires_grad for p in stage2.predictor.parameters())
    assert len(stage2.prediction_cache) == 3 * 8  # every training sample seen (3 batches of 8) is cached


def test_a_warm_start_trains_the_predictor_on_and_counts_its_epochs_on(tmp_path):
    dm, ckpt = trained_baseline(tmp_path, max_epochs=2)
    baseline = ClosedLoopSystem.load_from_checkpoint(str(ckpt), map_location="cpu")
    warm = system("ret_c", **{"system.predictor_checkpoint": f"'{ckpt}'"})
    trainer(tmp_path / "warm", enable_checkpointing=True,
            callbacks=[ModelCheckpoint(dirpath=tmp_path / "warm_ckpt", save_last=True)]).fit(warm, datamodule=dm)  # fmt: skip
    assert any(not torch.equal(v, baseline.predictor.state_dict()[k]) for k, v in warm.predictor.state_dict().items())
    assert warm.predictor_epochs == 2 + 1  # the baseline's two, then this run's one
    assert torch.load(tmp_path / "warm_ckpt" / "last.ckpt", weights_only=True)["predictor_epochs"] == 3


def test_predictor_checkpoint_errors_name_the_problem(tmp_path):
    from retrospect.utils.checkpoints import PredictorCheckpointError

    missing = system("ret_c", **{"system.freeze_predictor": "true", "system.predictor_checkpoint": "/nope.ckpt"})
    with pytest.raises(PredictorCheckpointError, match="does not exist; train the baseline first"):
        missing.load_predictor_checkpoint()
    _, ckpt = trained_baseline(tmp_path, max_steps=1)
    other = system("ret_c", K=2, **{"system.predictor_checkpoint": f"'{ckpt}'"})
    with pytest.raises(PredictorCheckpointError, match=r"different predictor: model keys \['num_modes'\]"):
        other.load_predictor_checkpoint()
    with pytest.raises(ValueError, match="freeze_predictor=true with head=none"):
        system("none", **{"system.freeze_predictor": "true", "system.predictor_checkpoint": "/x.ckpt"})


def test_frozen_predictions_are_cached_per_sample_and_checked(tmp_path):
    from retrospect.models.base import StepInputs
    from retrospect.systems.prediction_cache import PredictionCache, StalePredictionCacheError

    dm = datamodule(tmp_path)
    dm.setup()
    batch = next(iter(dm.train_dataloader()))
    assert len(set(batch.source_ids)) == batch.num_scenarios
    predictor = system("none").predictor.eval()
    calls = []

    def run(b):
        calls.append(1)
        with torch.no_grad():
            return predictor(StepInputs.from_batch(b))

    cache = PredictionCache()
    first = cache.predict(batch, lambda: run(batch))
    again = cache.predict(batch, lambda: run(batch))
    assert len(calls) == 1 and len(cache) == batch.num_scenarios
    for name in ("loc", "scale", "logits"):
        torch.testing.assert_close(getattr(again, name), getattr(first, name), rtol=0, atol=0)
    # a reordered batch is served in its own order
    order = torch.arange(batch.num_scenarios - 1, -1, -1)
    flipped = type(batch)(**{**batch.__dict__, "target_future": batch.target_future[order],
                             "agent_history": batch.agent_history[order],
                             "source_ids": tuple(reversed(batch.source_ids))})  # fmt: skip
    s, r = batch.num_scenarios, batch.num_steps
    torch.testing.assert_close(cache.predict(flipped, lambda: run(flipped)).loc.view(s, r, -1)[0], first.loc.view(s, r, -1)[-1])
    changed = type(batch)(**{**batch.__dict__, "target_future": batch.target_future + 1.0})
    with pytest.raises(StalePredictionCacheError, match="changed since its prediction was cached"):
        cache.predict(changed, lambda: run(changed))
    # validation's cache computes a sample anew whose agents changed (another agent dropout), and keeps that
    moved = type(batch)(**{**batch.__dict__, "agent_history": batch.agent_history * 0.5})
    lenient = PredictionCache(strict=False)
    lenient.predict(batch, lambda: run(batch))
    calls.clear()
    anew = lenient.predict(moved, lambda: run(moved))
    assert len(calls) == 1 and not torch.equal(anew.loc, first.loc)
    torch.testing.assert_close(lenient.predict(moved, lambda: run(moved)).loc, anew.loc, rtol=0, atol=0)
    assert len(calls) == 1


def test_a_frozen_predictors_validation_outputs_are_cached_and_bitwise_those_computed_anew(tmp_path):
    dm, ckpt = trained_baseline(tmp_path)
    stage2 = system("ret_c", **{"system.freeze_predictor": "true", "system.predictor_checkpoint": f"'{ckpt}'"})
    fit = trainer(tmp_path / "stage2", max_epochs=2, num_sanity_val_steps=1)
    fit.fit(stage2, datamodule=dm)
    assert len(stage2.validation_cache) == 2 * 16  # the two validation batches of 16, once, sanity check included
    served = fit.validate(stage2, datamodule=dm, verbose=False)[0]
    stage2.validation_cache.entries.clear()
    computed = fit.validate(stage2, datamodule=dm, verbose=False)[0]
    assert served == computed and served["val/minADE"] > 0
    fit.test(stage2, datamodule=dm, verbose=False)  # a test pass (eval.py) computes afresh and keeps nothing
    assert len(stage2.validation_cache) == 2 * 16


def test_validation_logs_a_prediction_figure_with_the_buffer(tmp_path):
    from lightning.pytorch.loggers import TensorBoardLogger
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    L.seed_everything(0)
    sys_ = system("ret_c", **{"system.figure_every_n_epochs": 1})
    trainer(tmp_path, logger=TensorBoardLogger(str(tmp_path / "tb"), name="", version="")).fit(
        sys_, datamodule=datamodule(tmp_path)
    )
    batch, final, probs, past = sys_._first_val_batch
    assert final.shape[:2] == probs.shape[:2] == (batch.num_scenarios, STEPS) and len(past) == STEPS
    events = EventAccumulator(str(tmp_path / "tb")).Reload()
    assert "val/predictions" in events.Tags()["images"]
