"""Beyond one process: the Hydra launchers (SLURM and local submitit, joblib) and the Optuna sweeper compose with the
project's configs, a joblib multirun really runs two jobs at once, DDP refuses a Hydra multirun it would restart, and
the GPU profile (trainer=gpu: bf16-mixed, pinned batches) builds and trains on CPU."""

from __future__ import annotations

import json
import math

import lightning as L
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.utils import instantiate
from lightning.pytorch.plugins.precision import MixedPrecision
from lightning.pytorch.strategies import SingleDeviceStrategy
from torch.utils.data._utils.pin_memory import pin_memory

from commands import succeeded_in_subprocess as run
from retrospect.config.validation import validate_config
from retrospect.errors import ConfigValueError
from retrospect.train import CONFIG_DIR, build_datamodule, check_process_launch
from test_config import compose_train, resolved
from test_system import datamodule, system


def compose_with_hydra(overrides: list[str]):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return compose(config_name="train", overrides=overrides, return_hydra_config=True)


# ---- launchers and sweeper: composition ---------------------------------------------------------------------------
@pytest.mark.parametrize("trainer, tasks", [("default", 1), ("gpu", 1), ("ddp", 2)])
def test_slurm_launcher_asks_for_one_task_and_one_gpu_per_device(trainer, tasks):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="extra slurm (hydra-submitit-launcher)")
    cfg = compose_with_hydra(["hydra/launcher=slurm", f"trainer={trainer}"])
    launcher = instantiate(cfg.hydra.launcher)
    assert type(launcher).__name__ == "SlurmLauncher"
    params = launcher.params
    assert params["tasks_per_node"] == params["gpus_per_node"] == tasks and params["nodes"] == 1
    assert params["submitit_folder"].startswith(cfg.hydra.sweep.dir) and params["timeout_min"] > 0


def test_local_launchers_compose():
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="extra slurm (hydra-submitit-launcher)")
    local = instantiate(compose_with_hydra(["hydra/launcher=local_gpus", "trainer=gpu"]).hydra.launcher)
    assert type(local).__name__ == "LocalLauncher" and local.params["gpus_per_node"] == 1
    joblib = compose_with_hydra(["hydra/launcher=local_cpus"]).hydra.launcher
    assert joblib._target_.endswith("JoblibLauncher") and joblib.n_jobs == 2


def test_optuna_head_search_composes_and_every_corner_of_its_space_is_a_valid_run():
    pytest.importorskip("hydra_plugins.hydra_optuna_sweeper", reason="extra optuna (hydra-optuna-sweeper)")
    from hydra_plugins.hydra_optuna_sweeper._impl import create_optuna_distribution_from_override

    cfg = compose_with_hydra(["hydra/sweeper=head_search", "experiment=sumo_retro"])
    sweeper = cfg.hydra.sweeper
    assert sweeper._target_.endswith("OptunaSweeper") and sweeper.direction == "minimize" and sweeper.sampler.seed == 0
    instantiate(sweeper)  # every option is one the sweeper takes
    space = {o.key_or_group: create_optuna_distribution_from_override(o)
             for o in OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in sweeper.params.items()])}  # fmt: skip
    assert set(space) == {"head.dim", "head.num_layers", "optimizer.lr"}
    assert space["head.dim"].choices == (64, 128, 256)
    assert (space["head.num_layers"].low, space["head.num_layers"].high) == (1, 3)
    assert (space["optimizer.lr"].low, space["optimizer.lr"].high) == (1e-4, 3e-3)
    for dim in space["head.dim"].choices:
        for layers in (1, 3):
            for lr in (1e-4, 3e-3):
                trial = compose_train(["experiment=sumo_retro", f"head.dim={dim}", f"head.num_layers={layers}",
                                       f"optimizer.lr={lr}"])  # fmt: skip
                validate_config(trial)  # e.g. head.dim a multiple of head.num_heads


# ---- launchers: running ---------------------------------------------------------------------------------------------
def test_joblib_launcher_runs_a_two_job_multirun(tiny_sumo, tmp_path):
    proc = run("retrospect.train", "-m", "hydra/launcher=local_cpus", "head=ret_s,ret_c", "experiment=quick", "B=2",
               "logger=none", "trainer.enable_progress_bar=false", "trainer.max_epochs=1", "data.limit_train=4",
               "data.limit_val=4", "data.batch_size=4", "data.eval_batch_size=4", *tiny_sumo,
               f"hydra.sweep.dir={tmp_path}", "hydra.sweep.subdir=${hydra.job.num}")  # fmt: skip
    assert "Joblib.Parallel(n_jobs=2" in proc.stdout + proc.stderr
    records = [json.loads((tmp_path / job / "metrics.json").read_text()) for job in ("0", "1")]
    heads = {r["head"]: r["minADE"][-1] for r in records}
    assert set(heads) == {"ret_s", "ret_c"} and all(math.isfinite(v) for v in heads.values())


def test_ddp_in_a_hydra_multirun_is_refused_with_the_way_out():
    cfg = compose_with_hydra(["trainer=ddp"])
    cfg.hydra.mode = "MULTIRUN"
    trainer = L.Trainer(strategy="ddp", devices=2, accelerator="cpu", logger=False, enable_checkpointing=False)
    check_process_launch(trainer)  # a single run: Lightning starts rank 1 by re-running the command line
    HydraConfig.instance().set_config(cfg)
    try:
        with pytest.raises(ConfigValueError, match="hydra/launcher=slurm"):
            check_process_launch(trainer)
    finally:
        HydraConfig.instance().cfg = None


# ---- trainer=gpu on CPU -------------------------------------------------------------------------------------------
def gpu_profile_trainer(tmp_path, **kw) -> L.Trainer:
    cfg = resolved(compose_train(["trainer=gpu"]), tmp_path)
    assert (cfg.trainer.accelerator, cfg.trainer.devices, cfg.trainer.precision) == ("gpu", 1, "bf16-mixed")
    return instantiate(cfg.trainer, accelerator="cpu", logger=False, enable_checkpointing=False, **kw)


def test_gpu_profile_builds_a_bf16_single_device_trainer_and_a_pinned_loader(tmp_path):
    trainer = gpu_profile_trainer(tmp_path)
    assert trainer.precision == "bf16-mixed" and isinstance(trainer.precision_plugin, MixedPrecision)
    assert isinstance(trainer.strategy, SingleDeviceStrategy) and trainer.num_devices == 1
    cfg = compose_train(["trainer=gpu"])
    assert cfg.data.pin_memory and cfg.data.num_workers > 0
    assert build_datamodule(cfg.data).pin_memory  # the SUMO data module of the profile
    dm = datamodule(tmp_path, pin_memory=True)
    dm.setup("fit")
    assert dm.train_dataloader().pin_memory and dm.val_dataloader().pin_memory


def test_a_pinned_batch_pins_every_tensor(tmp_path, monkeypatch):
    dm = datamodule(tmp_path)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    pinned = []
    monkeypatch.setattr(torch.Tensor, "pin_memory", lambda t, *a: pinned.append(t) or t)  # no accelerator here
    assert pin_memory(batch) is batch  # what the DataLoader's pinning thread does with a batch
    tensors = [v for v in vars(batch).values() if isinstance(v, torch.Tensor)]
    assert len(pinned) == len(tensors) == 13 and all(any(p is t for p in pinned) for t in tensors)


def test_laformer_trains_under_bf16_autocast_on_cpu(tmp_path):
    dm = datamodule(tmp_path, batch_size=2, eval_batch_size=2)  # bf16 on a CPU without bf16 units is slow
    dm.setup("fit")
    model = system("ret_c", model="laformer_nuscenes")
    batch = next(iter(dm.train_dataloader()))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        losses, pred, final, _ = model.losses(batch)
    assert pred.loc.dtype == final.dtype == torch.bfloat16  # autocast took effect
    losses["total"].backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert torch.isfinite(losses["total"]) and grads and all(torch.isfinite(g).all() for g in grads)
    # and the profile's own trainer (bf16-mixed, on CPU) through one training and one validation batch
    before = {k: v.clone() for k, v in model.state_dict().items()}
    gpu_profile_trainer(tmp_path, max_epochs=1, limit_train_batches=1, limit_val_batches=1, enable_progress_bar=False,
                        enable_model_summary=False, default_root_dir=str(tmp_path)).fit(model, datamodule=dm)  # fmt: skip
    assert any(not torch.equal(v, before[k]) for k, v in model.state_dict().items() if k.startswith("head."))
    assert all(math.isfinite(v) for v in model.results["val"]["minADE"])
