"""Data-parallel runs (trainer=ddp: 2 CPU processes, gloo) validate exactly like one process on the same weights.

The metrics are torchmetrics sums added across the ranks; validation evaluates every scenario once (an odd number of
them here, which a padding DistributedSampler would bias); the per-scenario minADE comes back in the data set's order
and rank 0 writes metrics.json and per_scenario.npz. The training order is the epoch permutation of one process,
sharded per rank by Lightning, and replays exactly on resume.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import lightning as L
import numpy as np
import pytest
from lightning.pytorch.trainer.connectors.data_connector import _get_distributed_sampler
from lightning.pytorch.utilities.data import _is_dataloader_shuffled

from commands import succeeded
from commands import succeeded_in_subprocess as run
from retrospect.errors import ConfigValueError
from retrospect.train import check_process_launch
from test_system import datamodule

VAL_SCENARIOS = 33  # odd: with 2 ranks a padding sampler evaluates one scenario twice
TINY_RUN = ["experiment=quick", "head=ret_c", "B=3", "logger=none", "trainer.enable_progress_bar=false",
            "data.limit_train=32", f"data.limit_val={VAL_SCENARIOS}", "data.batch_size=8", "data.eval_batch_size=8"]  # fmt: skip


def results(run_dir) -> tuple[dict, np.ndarray, np.ndarray]:
    with np.load(run_dir / "per_scenario.npz") as d:
        return json.loads((run_dir / "metrics.json").read_text()), d["source_ids"], d["minADE"]


def assert_same_validation(a, b) -> None:
    (record_a, ids_a, per_a), (record_b, ids_b, per_b) = a, b
    for m in ("minADE", "minFDE", "MR"):
        assert record_a[m] == pytest.approx(record_b[m], rel=1e-6), m
    np.testing.assert_array_equal(ids_a, ids_b)
    np.testing.assert_allclose(per_a, per_b, rtol=1e-6)


@pytest.fixture(scope="module")
def runs(tiny_sumo, tmp_path_factory):
    """A 2-process training run, then its best checkpoint evaluated by one process."""
    tmp = tmp_path_factory.mktemp("ddp")
    run("retrospect.train", "trainer=ddp", "trainer.max_epochs=2", *TINY_RUN, *tiny_sumo, f"hydra.run.dir={tmp / 'train'}")
    checkpoint = json.loads((tmp / "train" / "metrics.json").read_text())["checkpoint"]
    # one process needs no subprocess of its own: a fork of the tests' job server (bitwise one, test_job_server.py)
    succeeded("retrospect.eval", f"ckpt_path={checkpoint}", "logger=none", f"hydra.run.dir={tmp / 'eval1'}")
    return tmp, checkpoint


@pytest.mark.slow
def test_ddp_training_validates_like_one_process_on_the_same_weights(runs):
    tmp, _ = runs
    assert (tmp / "train" / "train_ddp_process_1.log").is_file()  # rank 1 ran, in the same run directory
    ddp = results(tmp / "train")
    record, ids, per_scenario = ddp
    assert len(record["minADE"]) == record["R"] == per_scenario.shape[1]
    assert len(ids) == len(set(ids)) == VAL_SCENARIOS  # every scenario once, none twice
    assert_same_validation(ddp, results(tmp / "eval1"))


@pytest.mark.slow
def test_ddp_evaluation_equals_one_process(runs, tiny_sumo):
    tmp, checkpoint = runs
    run("retrospect.eval", "trainer=ddp", f"ckpt_path={checkpoint}", "logger=none", f"hydra.run.dir={tmp / 'eval2'}")
    assert (tmp / "eval2" / "train_ddp_process_1.log").is_file()
    assert_same_validation(results(tmp / "eval2"), results(tmp / "eval1"))


def rank_orders(loader, epoch: int) -> list[list[int]]:
    """What each of 2 ranks draws in ``epoch``: Lightning's own replacement of the training loader's sampler, given
    the epoch as Lightning's fit loop does at the start of every epoch (also of a resumed one)."""
    orders = []
    for rank in range(2):
        sampler = _get_distributed_sampler(loader, _is_dataloader_shuffled(loader), overfit_batches=0, num_replicas=2,
                                           rank=rank)  # fmt: skip
        sampler.set_epoch(epoch)
        orders.append(list(sampler))
    return orders


def test_training_order_is_sharded_per_rank_and_replays_on_resume(tmp_path):
    def train_loader():
        L.seed_everything(3)  # the run's seed: the order follows it
        dm = datamodule(tmp_path, limit_train=11)
        dm.setup("fit")
        return dm.train_dataloader()

    loader = train_loader()
    for epoch in range(3):
        loader.sampler.set_epoch(epoch)
        order = list(loader.sampler)  # what one process draws
        padded = order + order[:1]  # 11 samples: 6 per rank, the first one drawn twice
        assert rank_orders(loader, epoch) == [padded[0::2], padded[1::2]]  # the same order, dealt out
    assert rank_orders(loader, 0) != rank_orders(loader, 1)  # a fresh order every epoch
    assert rank_orders(train_loader(), 2) == rank_orders(loader, 2)  # a resumed run draws what it would have


def test_validation_gives_every_scenario_to_exactly_one_rank(tmp_path):
    dm = datamodule(tmp_path)
    scenarios = list(range(11))
    assert dm._eval_sampler(scenarios) is None  # no trainer / one process: the plain sequential order
    shards = []
    for rank in range(2):
        dm.trainer = SimpleNamespace(world_size=2, global_rank=rank)
        shards.append(list(dm._eval_sampler(scenarios)))
    assert sorted(shards[0] + shards[1]) == scenarios and {len(s) for s in shards} == {5, 6}
    dm.trainer = SimpleNamespace(world_size=3, global_rank=0)
    with pytest.raises(ConfigValueError, match="2 validation scenarios for 3 processes"):
        dm._eval_sampler(scenarios[:2])


def test_spawned_ranks_are_refused_since_their_results_would_stay_in_them():
    trainer = L.Trainer(strategy="ddp_spawn", devices=2, accelerator="cpu", logger=False, enable_checkpointing=False)
    with pytest.raises(ConfigValueError, match="trainer=ddp"):
        check_process_launch(trainer)
