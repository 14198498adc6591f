"""The commands end to end on a tiny SUMO data set: train, then eval reproduces the validation numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from commands import command, succeeded

TINY_SUMO = [
    "data.source.train_networks=1", "data.source.val_networks=1", "data.source.duration=90",
    "data.source.warmup=30", "data.source.network_size=[3,3]", "data.source.num_workers=1",
    "data.source.progress=false",
]  # fmt: skip


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    run_dir = tmp / "train"
    succeeded("retrospect.train", "experiment=quick", "head=ret_c", "B=3", "trainer.max_epochs=2",
        "trainer.enable_progress_bar=false", f"paths.cache_dir={tmp / 'cache'}", f"hydra.run.dir={run_dir}",
        "data.limit_train=64", "data.limit_val=32", *TINY_SUMO)  # fmt: skip
    return tmp, run_dir


def test_train_writes_the_run_directory(trained):
    _, run_dir = trained
    record = json.loads((run_dir / "metrics.json").read_text())
    for key in ("dataset", "head", "K", "B", "R", "split", "agent_dropout", "minADE", "minFDE", "MR",
                "metric_conventions", "git_sha", "versions"):  # fmt: skip
        assert key in record, key
    assert record["dataset"] == "sumo" and record["head"] == "ret_c" and record["B"] == 3
    assert len(record["minADE"]) == len(record["MR"]) == record["R"] == 7
    assert (run_dir / "checkpoints" / "last.ckpt").is_file()
    assert (run_dir / ".hydra" / "config.yaml").is_file()
    assert list((run_dir / "tensorboard").glob("events.out.tfevents.*"))
    assert (run_dir / "csv" / "metrics.csv").is_file()


def test_eval_reproduces_training_validation_and_runs_ood(trained):
    tmp, run_dir = trained
    record = json.loads((run_dir / "metrics.json").read_text())
    ckpt = record["checkpoint"]
    out = tmp / "eval"
    succeeded("retrospect.eval", f"ckpt_path={ckpt}", f"hydra.run.dir={out}", "logger=none")
    again = json.loads((out / "metrics.json").read_text())
    for m in ("minADE", "minFDE", "MR"):
        assert again[m] == pytest.approx(record[m], abs=1e-6), m
    ood_dir = tmp / "ood"
    succeeded("retrospect.eval", f"ckpt_path={ckpt}", f"hydra.run.dir={ood_dir}", "logger=none", "eval.agent_dropout=0.1")
    ood = json.loads((ood_dir / "metrics.json").read_text())
    assert ood["agent_dropout"] == 0.1 and len(ood["minADE"]) == 7
    missed = ood["agents_missed"]  # counted over the evaluated rollouts: about a tenth of their non-target agents
    assert missed["rollouts"] == len(np.load(ood_dir / "per_scenario.npz")["source_ids"]) and missed["agents"] > 0
    assert 0.05 < missed["agents_missed"] / missed["agents"] < 0.15 and "agents_missed" not in record
    assert ood["minADE"] != record["minADE"]
    near_dir = tmp / "ood_nearest"
    succeeded("retrospect.eval", f"ckpt_path={ckpt}", f"hydra.run.dir={near_dir}", "logger=none", "eval=ood_nearest")
    near = json.loads((near_dir / "metrics.json").read_text())
    assert near["agent_dropout_select"] == "nearest" and near["minADE"] not in (record["minADE"], ood["minADE"])


def test_second_stage_trains_a_head_on_the_frozen_predictor(trained):
    tmp, run_dir = trained
    ckpt = run_dir / "checkpoints" / "last.ckpt"
    out = tmp / "stage2"
    succeeded("retrospect.train", "experiment=quick", "head=ret_s", "B=3", "trainer.max_epochs=1", "logger=none",
        "trainer.enable_progress_bar=false", "system.freeze_predictor=true", f"system.predictor_checkpoint={ckpt}",
        f"paths.cache_dir={tmp / 'cache'}", f"hydra.run.dir={out}", "data.limit_train=64", "data.limit_val=32",
        *TINY_SUMO)  # fmt: skip
    import torch

    first = torch.load(ckpt, map_location="cpu", weights_only=True)["state_dict"]
    second = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)["state_dict"]
    pred_keys = [k for k in first if k.startswith("predictor.")]
    assert pred_keys and all(torch.equal(first[k], second[k]) for k in pred_keys)
    assert json.loads((out / "metrics.json").read_text())["head"] == "ret_s"


def test_data_command_prints_counts_and_draws(trained, tmp_path):
    tmp, _ = trained
    png = tmp_path / "rollout.png"
    proc = succeeded("retrospect.data", f"paths.cache_dir={tmp / 'cache'}", f"plot={png}", f"hydra.run.dir={tmp_path}",
               *TINY_SUMO)  # fmt: skip
    summary = json.loads(proc.stdout[: proc.stdout.rindex("}") + 1])
    assert summary["train"]["samples"] > 0 and summary["val"]["samples"] > 0
    assert "discarded" in summary["train"] and "agent_dropout" not in summary["val"]
    assert png.stat().st_size > 10_000
    # with an OOD dropout, what it misses on the evaluated split: every non-target agent at p=1
    proc = succeeded("retrospect.data", f"paths.cache_dir={tmp / 'cache'}", "data.agent_dropout=1.0",
                     f"hydra.run.dir={tmp_path / 'ood'}", *TINY_SUMO)  # fmt: skip
    dropout = json.loads(proc.stdout[: proc.stdout.rindex("}") + 1])["val"]["agent_dropout"]
    assert dropout["p"] == 1.0 and dropout["rollouts"] == summary["val"]["samples"]
    assert dropout["agents_missed"] == dropout["agents"] > 0 and "agent_dropout" not in summary["train"]


def test_typo_fails_before_any_work(tmp_path):
    proc = command("retrospect.train", "data.rolout_steps=3", f"hydra.run.dir={tmp_path}")
    assert proc.returncode != 0
    assert "rolout_steps" in proc.stderr
    assert not (tmp_path / "checkpoints").exists()
