"""``python -m retrospect.train [overrides]``: closed-loop training, then validation of the best checkpoint.

Writes into its run directory: .hydra/, checkpoints/ (last.ckpt and the best), TensorBoard events, a CSV of
metrics and ``metrics.json`` (per-rollout-step minADE / minFDE / MR of the best checkpoint on the validation split).
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import hydra
import lightning as L
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from hydra.utils import instantiate
from lightning.pytorch.strategies.launchers import _MultiProcessingLauncher, _SubprocessScriptLauncher
from omegaconf import DictConfig, OmegaConf

from retrospect.cli_errors import report_named_errors
from retrospect.config.options import config_of
from retrospect.config.schema import project_root, register_configs
from retrospect.config.validation import validate_config
from retrospect.data.transforms import AgentDropoutConfig
from retrospect.errors import ConfigValueError
from retrospect.systems.closed_loop import ClosedLoopSystem
from retrospect.utils.csv_log import keep_before_resume
from retrospect.utils.run_info import write_metrics_json, write_per_scenario

log = logging.getLogger("retrospect.train")
register_configs()
CONFIG_DIR = str(Path(project_root()) / "conf")


def build_system(cfg: DictConfig) -> ClosedLoopSystem:
    """The system of a composed config. B goes to the system alone, K and T_f to the predictor alone (model config:
    ``num_modes: ${K}``, ``future_len: ${data.future}``); the system builds the head with them."""
    # plain builtins only (enums as strings), so checkpoints load under torch's weights_only unpickler
    c = lambda node: OmegaConf.to_container(node, resolve=True, enum_to_str=True)  # noqa: E731
    return ClosedLoopSystem(
        model=c(cfg.model),
        head=c(cfg.head),
        buffer_size=cfg.B,
        num_steps=cfg.data.steps,
        optimizer=c(cfg.optimizer),
        scheduler=c(cfg.scheduler) or None,
        metrics=c(cfg.metrics),
        buffer=c(cfg.system.buffer),
        head_loss_weight=cfg.system.head_loss_weight,
        head_trains_predictor=cfg.system.head_trains_predictor,
        predictor_checkpoint=cfg.system.predictor_checkpoint,
        freeze_predictor=cfg.system.freeze_predictor,
        figure_every_n_epochs=cfg.system.figure_every_n_epochs,
        data_name=cfg.data.name,
        data_config=c(cfg.data),
    )


def build_datamodule(data_cfg: DictConfig | dict, eval_cfg: DictConfig | None = None):
    """The data module of ``data_cfg``; ``eval_cfg`` (the ``eval`` node) brings the agent dropout of val/test: its
    ``AgentDropoutConfig`` replaces the data's."""
    data_cfg = OmegaConf.create(data_cfg) if isinstance(data_cfg, dict) else data_cfg
    dropout = {} if eval_cfg is None else dataclasses.asdict(config_of(AgentDropoutConfig, eval_cfg))
    return instantiate(data_cfg, **dropout, _recursive_=False)


def build_trainer(cfg: DictConfig, output_dir: str) -> L.Trainer:
    loggers = [instantiate(v) for v in (cfg.get("logger") or {}).values()]

    def wanted(target: str) -> bool:  # callbacks that would refuse to run with this trainer are left out
        if target.endswith("ProgressBar"):
            return cfg.trainer.get("enable_progress_bar", True)
        return bool(loggers) or not target.endswith("LearningRateMonitor")  # it needs a logger (logger=none)

    callbacks = [instantiate(v) for v in (cfg.get("callbacks") or {}).values() if wanted(v["_target_"])]
    trainer = instantiate(cfg.trainer, logger=loggers or False, callbacks=callbacks)
    check_process_launch(trainer)
    return trainer


def check_process_launch(trainer: L.Trainer) -> None:
    """The ways of starting DDP ranks the commands support: Lightning re-running this command line once per
    device (strategy ddp, a single run) or a cluster (SLURM: one task per device, e.g. hydra/launcher=slurm)."""
    launcher = trainer.strategy.launcher
    if isinstance(launcher, _MultiProcessingLauncher):
        raise ConfigValueError(f"trainer.strategy={trainer.strategy.__class__.__name__} starts its processes by "
                               "spawning (or forking) them: the results (metrics.json, per_scenario.npz) would stay "
                               "in them; use trainer=ddp (strategy ddp)")  # fmt: skip
    if (isinstance(launcher, _SubprocessScriptLauncher) and trainer.num_devices > 1 and HydraConfig.initialized()
            and HydraConfig.get().mode == RunMode.MULTIRUN):  # fmt: skip
        raise ConfigValueError(f"trainer.devices={trainer.num_devices} with strategy ddp in a Hydra multirun (-m): "
                               "Lightning starts the other processes by re-running the command line, which would "
                               "start the sweep again; sweep with hydra/launcher=slurm (SLURM starts one task per "
                               "device) or run each multi-device job on its own")  # fmt: skip


def result_record(cfg: DictConfig, system: ClosedLoopSystem, split: str, stage: str, agent_dropout: float,
                  checkpoint: str | None) -> dict:  # fmt: skip
    res = system.results.get(stage, {})
    return {
        "dataset": cfg.data.name if "data" in cfg else system.hparams.data_name,
        "head": system.head_name,
        "model": system.hparams.model.get("_target_", "").rsplit(".", 1)[-1],
        "memory": int(system.hparams.model.get("memory") or 0),  # LAformer's latent memory (M steps; 0: none)
        "K": system.num_modes,
        "B": system.buffer_size,
        "R": system.hparams.num_steps,
        "split": split,
        "agent_dropout": agent_dropout,
        "seed": cfg.seed,
        **({"head_seed": cfg.head_seed} if cfg.get("head_seed") is not None else {}),
        "minADE": res.get("minADE"),
        "minFDE": res.get("minFDE"),
        "MR": res.get("MR"),
        "metric_conventions": system.metric_conventions,
        "predictor_epochs": system.predictor_epochs,
        "checkpoint": checkpoint,
    }


def run(cfg: DictConfig) -> dict:
    validate_config(cfg)  # ranges, optimizer and scheduler: before any data is built
    output_dir = cfg.paths.output_dir
    finished = Path(output_dir) / "metrics.json"
    if cfg.resume and finished.is_file():
        log.info("resume=true: %s exists, nothing to do", finished)
        return json.loads(finished.read_text())
    L.seed_everything(cfg.seed if cfg.get("head_seed") is None else cfg.head_seed, workers=True)
    datamodule = build_datamodule(cfg.data)
    system = build_system(cfg)
    ckpt_path = cfg.ckpt_path
    last = Path(output_dir) / "checkpoints" / "last.ckpt"
    if ckpt_path == "last" or (cfg.resume and ckpt_path is None and last.is_file()):
        ckpt_path = str(last)
        keep_before_resume(Path(output_dir))  # before the CSV logger starts (it deletes the curve so far)
    trainer = build_trainer(cfg, output_dir)
    trainer.fit(system, datamodule=datamodule, ckpt_path=ckpt_path)
    best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback else ""
    if cfg.trainer.get("fast_dev_run"):
        log.info("fast_dev_run: skipping the final validation of the best checkpoint")
        return {}
    trainer.validate(system, datamodule=datamodule, ckpt_path=best or None, verbose=False)
    record = result_record(cfg, system, "val", "val", 0.0, best or None)
    if not trainer.is_global_zero:  # every DDP rank runs this command (metrics synced); rank 0 writes the files
        return record
    for lg in trainer.loggers:
        if hasattr(lg, "log_hyperparams") and type(lg).__name__ == "TensorBoardLogger":
            flat = {k: str(v) for k, v in _flatten(OmegaConf.to_container(cfg, resolve=True)).items()}
            lg.log_hyperparams(flat, {f"hparams/{m}": record[m][-1] for m in ("minADE", "minFDE", "MR")})
    write_per_scenario(Path(output_dir) / "per_scenario.npz", system.per_scenario.get("val"))
    path = write_metrics_json(Path(output_dir) / "metrics.json", record)
    log.info("final-step val minADE %.3f minFDE %.3f MR %.3f -> %s", record["minADE"][-1], record["minFDE"][-1],
             record["MR"][-1], path)  # fmt: skip
    print(f"run directory: {output_dir}")
    return record


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "/"))
        else:
            out[key] = v
    return out


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="train")
@report_named_errors
def main(cfg: DictConfig) -> float | None:
    record = run(cfg)
    # returned for Hydra sweepers (e.g. Optuna) that minimise the final-step minADE
    return record["minADE"][-1] if record.get("minADE") else None


if __name__ == "__main__":
    main()
