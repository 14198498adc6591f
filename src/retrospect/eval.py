"""``python -m retrospect.eval ckpt_path=PATH [eval.agent_dropout=0.1] [split=val]``.

Rebuilds the system from the checkpoint alone; the data config is the one stored in the checkpoint (so the
evaluation sees exactly the training-time preprocessing), with any ``data.*`` overrides from the command line
applied on top, or a different data set when ``data=<name>`` is given. Writes ``metrics.json`` in its run dir.
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
import lightning as L
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from retrospect.config.schema import register_configs
from retrospect.errors import RetrospectError
from retrospect.systems.closed_loop import ClosedLoopSystem
from retrospect.train import CONFIG_DIR, build_datamodule, build_trainer, result_record
from retrospect.utils.run_info import write_metrics_json

log = logging.getLogger("retrospect.eval")
register_configs()


def data_config_for_eval(cfg: DictConfig, system: ClosedLoopSystem, overrides: list[str]) -> DictConfig:
    """The checkpoint's data config, unless ``data=<name>`` was chosen; ``data.*`` overrides apply on top."""
    stored = system.hparams.get("data_config")
    chose_data = any(o.split("=", 1)[0].lstrip("+~") == "data" for o in overrides)
    if stored is None or chose_data or not cfg.use_training_data_config:
        return cfg.data
    data = OmegaConf.create(stored)
    dotted = [o.lstrip("+") for o in overrides if o.lstrip("+").startswith("data.")]
    if dotted:
        data = OmegaConf.merge(data, OmegaConf.from_dotlist([d[len("data."):] for d in dotted]))
    return data


def run(cfg: DictConfig, overrides: list[str] | None = None) -> dict:
    L.seed_everything(cfg.seed, workers=True)
    ckpt = Path(cfg.ckpt_path)
    if not ckpt.is_file():
        raise RetrospectError(f"checkpoint {ckpt} does not exist; pass ckpt_path=<run dir>/checkpoints/last.ckpt")
    if cfg.split != "val":
        raise RetrospectError(f"split={cfg.split!r}: the sources provide 'train' and 'val'; evaluate on 'val'")
    system = ClosedLoopSystem.load_from_checkpoint(str(ckpt), map_location="cpu")
    system.blank_buffer = cfg.eval.blank_buffer
    data_cfg = data_config_for_eval(cfg, system, overrides or [])
    datamodule = build_datamodule(data_cfg, cfg.eval)
    output_dir = cfg.paths.output_dir
    trainer = build_trainer(cfg, output_dir)  # no callbacks: evaluation writes no checkpoints
    trainer.test(system, datamodule=datamodule, verbose=False)
    record = result_record(cfg, system, cfg.split, "test", cfg.eval.agent_dropout, str(ckpt))
    record["dataset"] = data_cfg.name  # the evaluated data, which may differ from the composed default
    record["blank_buffer"] = cfg.eval.blank_buffer
    record["agent_dropout_select"] = cfg.eval.agent_dropout_select
    path = write_metrics_json(Path(output_dir) / "metrics.json", record)
    log.info("%s minADE per step %s -> %s", record["head"], [round(v, 3) for v in record["minADE"]], path)
    print(f"run directory: {output_dir}")
    return record


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="eval")
def main(cfg: DictConfig) -> None:
    run(cfg, list(HydraConfig.get().overrides.task))


if __name__ == "__main__":
    main()
