"""Checks of a composed config that Hydra's type checks cannot make, run by each command before any work.

Ranges come from the schemas (fields declared with ``schema.ranged``, on any node whose schema is a dataclass,
found with ``OmegaConf.get_type``); the trainer node has no schema (any Lightning Trainer argument may be set), so
the options that would otherwise fail deep inside Lightning are listed here. The optimizer and LR scheduler
partials are built once on a probe parameter, so a bad ``optimizer.lr`` or a misspelt argument fails before data
is built. Every problem is reported in one ``ConfigValueError`` naming the option, its value and what it admits.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Optional

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from retrospect.config.schema import Bounds
from retrospect.errors import ConfigValueError

#: Lightning Trainer arguments checked when present (a wrong type or range there fails late, in Lightning's loops).
TRAINER_OPTIONS = {
    "max_epochs": Bounds(ge=1, also=(-1,), integer=True),
    "min_epochs": Bounds(ge=0, integer=True),
    "max_steps": Bounds(ge=1, also=(-1,), integer=True),
    "check_val_every_n_epoch": Bounds(ge=1, integer=True),
    "log_every_n_steps": Bounds(ge=1, integer=True),
    "accumulate_grad_batches": Bounds(ge=1, integer=True),
    "num_sanity_val_steps": Bounds(ge=-1, integer=True),
    "gradient_clip_val": Bounds(ge=0),
}


def range_problems(node: DictConfig, prefix: str = "", schema: Optional[type] = None) -> list[str]:
    """``"<key>=<value> ..."`` for every ranged field of ``node`` (and its sub-nodes) outside its bounds; ``schema``
    is the node's dataclass when the node itself is untyped (e.g. a data config read back from a checkpoint)."""
    schema = schema or OmegaConf.get_type(node)
    problems = []
    for key, bounds in _declared_bounds(schema).items():
        if key in node and not OmegaConf.is_missing(node, key):
            problems += _check(f"{prefix}{key}", node[key], bounds)
    for key in node:
        if OmegaConf.is_interpolation(node, key) or OmegaConf.is_missing(node, key):
            continue  # e.g. paths.output_dir: ${hydra:...}, resolvable only inside a Hydra run
        child = node[key]
        if isinstance(child, DictConfig):
            problems += range_problems(child, f"{prefix}{key}.")
    return problems


def _declared_bounds(schema: Any) -> dict[str, Bounds]:
    """The bounds of a dataclass's ranged fields; those of int fields say "an integer" in the message."""
    if not dataclasses.is_dataclass(schema):
        return {}
    hints = typing.get_type_hints(schema)
    return {f.name: dataclasses.replace(f.metadata["bounds"], integer=int in (hints[f.name], *typing.get_args(hints[f.name])))
            for f in dataclasses.fields(schema) if "bounds" in f.metadata}  # fmt: skip


def _check(key: str, value: Any, bounds: Bounds) -> list[str]:
    return [] if bounds.admits(value) else [f"{key}={value!r} is out of range: set it to {bounds.describe()}"]


def trainer_problems(trainer: DictConfig) -> list[str]:
    return [p for key, bounds in TRAINER_OPTIONS.items() if key in trainer
            for p in _check(f"trainer.{key}", trainer[key], bounds)]  # fmt: skip


def head_problems(head: DictConfig) -> list[str]:
    """The attention heads' rule across two options (heads without these options have nothing to check)."""
    if not head.get("_target_") or "num_heads" not in head or head.dim % head.num_heads == 0:
        return []
    return [f"head.dim={head.dim} must be a multiple of head.num_heads={head.num_heads} (attention splits it evenly)"]


def optimizer_problems(cfg: DictConfig) -> list[str]:
    """Build the optimizer and scheduler partials on one probe parameter: what fails here would fail at fit."""
    for name in ("optimizer", "scheduler"):
        node = cfg.get(name)
        if node and "_target_" not in node:  # e.g. an experiment's scheduler.step_size over scheduler=none
            return [f"{name} sets {sorted(node)} but names no _target_: choose {name}=<one of conf/{name}/> that "
                    "takes these keys, or drop them"]  # fmt: skip
    probe = [torch.nn.Parameter(torch.zeros(1))]
    try:
        optimizer = instantiate(cfg.optimizer)(probe)
    except Exception as e:  # noqa: BLE001 - any failure to build it is a config problem, reported by its cause
        return [f"optimizer ({cfg.optimizer.get('_target_')}) cannot be built: {_root_message(e)}; fix the optimizer.* "
                "options (conf/optimizer/)"]  # fmt: skip
    if not cfg.get("scheduler"):
        return []
    try:
        instantiate(cfg.scheduler)(optimizer)
    except Exception as e:  # noqa: BLE001
        return [f"scheduler ({cfg.scheduler.get('_target_')}) cannot be built: {_root_message(e)}; fix the scheduler.* "
                "options (conf/scheduler/)"]  # fmt: skip
    return []


def _root_message(e: BaseException) -> str:
    while e.__cause__ is not None:  # Hydra's InstantiationException wraps the library's own error
        e = e.__cause__
    return f"{type(e).__name__}: {e}"


def validate_config(cfg: DictConfig) -> None:
    """Raise one ``ConfigValueError`` listing every out-of-range option of a composed command config."""
    problems = range_problems(cfg)
    if cfg.get("trainer") is not None:
        problems += trainer_problems(cfg.trainer)
    if cfg.get("head") is not None:
        problems += head_problems(cfg.head)
    if cfg.get("optimizer") is not None:
        problems += optimizer_problems(cfg)
    if cfg.get("head_seed") is not None and not cfg.system.freeze_predictor:
        problems.append(f"head_seed={cfg.head_seed} seeds the head on a frozen predictor (two stages): set "
                        "system.freeze_predictor=true with system.predictor_checkpoint, or use seed")  # fmt: skip
    raise_problems(problems)


def raise_problems(problems: list[str]) -> None:
    if problems:
        raise ConfigValueError("; ".join(problems))
