"""``python -m retrospect.eval ckpt_path=PATH [eval.agent_dropout=0.1] [data.source.root=...]``.

Rebuilds the system from the checkpoint alone. The data config is the one stored in the checkpoint (so the
evaluation sees exactly the training-time preprocessing), with the command line's ``data.*`` overrides on top: the
checkpoint is read before Hydra composes, and its data group (``data=<its data set>``) is composed, so the overrides
are checked against that data set's schema. ``data=<another data set>`` evaluates on that one instead. Only the
evaluated split is built. Without ``ckpt_path``, ``model=<name>`` evaluates a predictor with nothing to train (e.g.
``model=constant_velocity K=1``). Writes ``metrics.json`` in its run dir.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
from pathlib import Path
from typing import Callable, Optional

import hydra
import lightning as L
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import OverrideParseException
from omegaconf import DictConfig, OmegaConf

from retrospect.cli_errors import report_named_errors
from retrospect.config.schema import DataConfig, MetricsConfig, register_configs
from retrospect.config.validation import raise_problems, range_problems, validate_config
from retrospect.errors import CheckpointError, RetrospectError
from retrospect.systems.closed_loop import ClosedLoopSystem
from retrospect.train import CONFIG_DIR, build_datamodule, build_trainer, result_record
from retrospect.utils.checkpoints import checkpoint_epochs
from retrospect.utils.run_info import write_metrics_json, write_per_scenario

log = logging.getLogger("retrospect.eval")
register_configs()


def checkpoint_hparams(path: str) -> dict:
    """The hyperparameters of a training checkpoint; {} when it cannot be read (``run`` then says why)."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True, mmap=True)  # mmap: the weights stay on disk
    except Exception:  # noqa: BLE001 - only a hint for composition; load_system reports a bad file by name
        return {}
    return (ckpt.get("hyper_parameters") or {}) if isinstance(ckpt, dict) else {}


def with_checkpoint_data(args: list[str]) -> list[str]:
    """The command line with ``data=<the checkpoint's data set>`` in front when ``ckpt_path`` is given and ``data=``
    is not: the ``data.*`` overrides are then checked against (and composed with) the checkpoint's own data group,
    not eval.yaml's default (which would refuse ``data.source.root`` for an INTERACTION checkpoint)."""
    parser, ckpt = OverridesParser.create(), None
    for arg in args:
        if arg.startswith("-") or "=" not in arg:
            continue  # Hydra's flags (-m, --cfg job, ...)
        try:
            override = parser.parse_override(arg)
        except OverrideParseException:
            return args  # Hydra reports it
        if override.key_or_group == "data":
            return args
        if override.key_or_group == "ckpt_path" and not override.is_sweep_override():
            ckpt = override.value()
    name = checkpoint_hparams(ckpt).get("data_name") if isinstance(ckpt, str) else None
    if not name or not (Path(CONFIG_DIR) / "data" / f"{name}.yaml").is_file():
        return args
    return [f"data={name}", *args]


def data_config_for_eval(cfg: DictConfig, stored: Optional[dict], overrides: list[str]) -> DictConfig:
    """The data an evaluation reads: the checkpoint's stored data config with the command line's ``data.*``
    overrides applied as Hydra composed them (so they may interpolate ``${paths.shared_data}``, add ``+key`` or
    delete ``~key``); ``paths.cache_dir`` moves the cache too. The composed config alone for another data set
    (``data=<other name>``), without a stored config, or with ``use_training_data_config=false``."""
    if stored is None or not cfg.use_training_data_config or stored.get("name") != cfg.data.name:
        return cfg.data
    data = OmegaConf.create(stored)
    composed = OmegaConf.create(OmegaConf.to_container(cfg.data, resolve=True))
    for override in OverridesParser.create().parse_overrides(overrides):
        key = "data.cache_dir" if override.key_or_group == "paths.cache_dir" else override.key_or_group
        if not key.startswith("data."):
            continue
        key = key[len("data."):]
        if override.is_delete():
            parent, _, leaf = key.rpartition(".")
            node = OmegaConf.select(data, parent) if parent else data
            if isinstance(node, DictConfig) and leaf in node:
                node.pop(leaf)
        else:
            OmegaConf.update(data, key, OmegaConf.select(composed, key), merge=False)
    return data


def load_system(ckpt_path: str) -> ClosedLoopSystem:
    ckpt = Path(ckpt_path)
    if not ckpt.is_file():
        raise CheckpointError(f"checkpoint {ckpt} does not exist; pass ckpt_path=<run dir>/checkpoints/last.ckpt")
    try:
        system = ClosedLoopSystem.load_from_checkpoint(str(ckpt), map_location="cpu")
    except RetrospectError:
        raise
    except Exception as e:  # noqa: BLE001 - a truncated file, another program's checkpoint, ...
        raise CheckpointError(f"checkpoint {ckpt} cannot be loaded ({type(e).__name__}: {e}); pass a checkpoint "
                              "written by retrospect.train (<run dir>/checkpoints/*.ckpt)") from e  # fmt: skip
    if system.predictor_epochs is None and not system.freeze_predictor:  # checkpoints written before the record
        system.predictor_epochs = checkpoint_epochs(ckpt)
    return system


def system_without_checkpoint(cfg: DictConfig) -> ClosedLoopSystem:
    """A predictor with nothing to train (a physics model) evaluated as the closed-loop baseline, no head."""
    if cfg.get("model") is None:
        raise CheckpointError("ckpt_path is not set: pass ckpt_path=<run dir>/checkpoints/last.ckpt, or model=<name> "
                              "for a predictor with nothing to train (e.g. model=constant_velocity K=1)")  # fmt: skip
    c = lambda node: OmegaConf.to_container(node, resolve=True, enum_to_str=True)  # noqa: E731
    system = ClosedLoopSystem(model=c(cfg.model), head=None, buffer_size=0, num_steps=cfg.data.steps,
                              optimizer={}, scheduler=None,
                              metrics=dataclasses.asdict(MetricsConfig()), buffer={}, data_name=cfg.data.name,
                              data_config=c(cfg.data))  # fmt: skip
    trainable = sum(p.numel() for p in system.parameters() if p.requires_grad)
    if trainable:
        name = HydraConfig.get().runtime.choices.get("model") if HydraConfig.initialized() else cfg.model._target_
        raise CheckpointError(f"the model ({name}) has {trainable:,} trainable parameters and ckpt_path is not set: "
                              "train it (python -m retrospect.train model=...) and pass ckpt_path=<run dir>/checkpoints/"
                              "last.ckpt")  # fmt: skip
    return system


def check_data_fits(system: ClosedLoopSystem, data_cfg: DictConfig) -> None:
    """The data's timing must be the one the checkpoint's predictor and metrics were built for."""
    hp = system.hparams
    built = {"history": (hp.model or {}).get("history_len"), "future": system.future_len, "steps": hp.num_steps}
    wrong = [f"data.{k}={data_cfg[k]} (the checkpoint's: {v})" for k, v in built.items() if v is not None and data_cfg[k] != v]
    if wrong:
        raise CheckpointError(f"the data does not fit the checkpoint: {', '.join(wrong)}; evaluate with the "
                              "checkpoint's values")  # fmt: skip


def checked_data(cfg: DictConfig, system: ClosedLoopSystem, overrides: list[str]) -> DictConfig:
    """The data a command on a checkpoint (eval, stream, submit) reads (``data_config_for_eval``), checked: the
    ranges of the stored config with the overrides on top, and its timing against the checkpoint's."""
    stored = system.hparams.get("data_config") if cfg.ckpt_path else None
    data_cfg = data_config_for_eval(cfg, stored, overrides)
    raise_problems(range_problems(data_cfg, "data.", DataConfig))
    check_data_fits(system, data_cfg)
    return data_cfg


def open_checkpoint(cfg: DictConfig, overrides: list[str]) -> tuple[ClosedLoopSystem, dict]:
    """Where a command that runs a checkpoint frame by frame (stream, submit) starts: its config checked, the seed
    and ``threads`` set, the checkpoint's system and the data it reads (``checked_data``, resolved)."""
    validate_config(cfg)
    L.seed_everything(cfg.seed)
    torch.set_num_threads(cfg.threads)
    system = load_system(cfg.ckpt_path)
    return system, OmegaConf.to_container(checked_data(cfg, system, overrides), resolve=True)


def run(cfg: DictConfig, overrides: list[str] | None = None) -> dict:
    validate_config(cfg)
    L.seed_everything(cfg.seed, workers=True)
    if cfg.ckpt_path and cfg.get("model") is not None:
        raise CheckpointError("model=... is for evaluation without a checkpoint; a checkpoint holds its own model: "
                              "drop model= or ckpt_path=")  # fmt: skip
    system = load_system(cfg.ckpt_path) if cfg.ckpt_path else system_without_checkpoint(cfg)
    system.blank_buffer = cfg.eval.blank_buffer
    data_cfg = checked_data(cfg, system, overrides or [])
    datamodule = build_datamodule(data_cfg, cfg.eval)  # trainer.test builds only the val split
    output_dir = cfg.paths.output_dir
    trainer = build_trainer(cfg, output_dir)  # no callbacks: evaluation writes no checkpoints
    trainer.test(system, datamodule=datamodule, verbose=False)
    record = result_record(cfg, system, cfg.split, "test", cfg.eval.agent_dropout, cfg.ckpt_path)
    record["dataset"] = data_cfg.name  # the evaluated data, which may differ from the composed default
    record["blank_buffer"] = cfg.eval.blank_buffer
    record["agent_dropout_select"] = cfg.eval.agent_dropout_select
    if datamodule.agent_dropout.p > 0:
        record["agents_missed"] = datamodule.agents_missed()
        log.info("agent dropout: %s", record["agents_missed"])
    if not trainer.is_global_zero:  # every DDP rank runs this command (metrics synced); rank 0 writes the files
        return record
    write_per_scenario(Path(output_dir) / "per_scenario.npz", system.per_scenario.get("test"))
    path = write_metrics_json(Path(output_dir) / "metrics.json", record)
    log.info("%s minADE per step %s -> %s", record["head"], [round(v, 3) for v in record["minADE"]], path)
    print(f"run directory: {output_dir}")
    return record


def checkpoint_command(config_name: str, run_fn: Callable[[DictConfig, list[str]], object]) -> Callable[[], None]:
    """The entry point of a command on a checkpoint (eval, stream, submit): read the checkpoint's data set first
    (``with_checkpoint_data``), then let Hydra compose ``conf/<config_name>.yaml`` and call ``run_fn(cfg,
    overrides)``; named errors print as one line."""

    def task(cfg: DictConfig) -> None:
        run_fn(cfg, list(HydraConfig.get().overrides.task))

    # Hydra names the job (and its log file) after the task's module: the command's, also under `python -m`
    main_spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    task.__module__ = main_spec.name if run_fn.__module__ == "__main__" and main_spec else run_fn.__module__
    hydra_main = hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name=config_name)(report_named_errors(task))

    def main() -> None:
        sys.argv[1:] = with_checkpoint_data(sys.argv[1:])
        hydra_main()

    return main


main = checkpoint_command("eval", run)


if __name__ == "__main__":
    main()
