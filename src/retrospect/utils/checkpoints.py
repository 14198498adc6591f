"""Loading the project's own checkpoints under torch's ``weights_only`` unpickler."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import logging
from pathlib import Path

import torch

from retrospect.errors import RetrospectError

log = logging.getLogger(__name__)


class PredictorCheckpointError(RetrospectError):
    """A ``system.predictor_checkpoint`` that is missing or holds a different predictor."""


def load_predictor_weights(predictor: torch.nn.Module, path: str | Path, model_config: dict) -> None:
    """Copy the ``predictor.*`` weights of a trained run's checkpoint into ``predictor``.

    The checkpoint's model config must equal ``model_config`` (same class and sizes), so a mismatch is reported by
    what differs rather than as a tensor-shape error deep in ``load_state_dict``. The one difference allowed: a
    predictor without latent memory warm-starts the same predictor with it (``model.memory`` > 0).
    """
    path = Path(path)
    if not path.is_file():
        raise PredictorCheckpointError(
            f"system.predictor_checkpoint={path} does not exist; train the baseline first "
            "(e.g. `python -m retrospect.train experiment=sumo_main head=none`) and pass its checkpoints/last.ckpt"
        )
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    stored = (ckpt.get("hyper_parameters") or {}).get("model")
    if stored is not None:
        stored, model_config = with_defaults(stored), with_defaults(model_config)
    diff = sorted(k for k in set(stored or {}) | set(model_config) if (stored or {}).get(k) != model_config.get(k))
    # a predictor without latent memory warm-starts the same predictor with memory: the memory starts fresh, and
    # as its output layer starts at zero the warm-started predictor predicts exactly what the checkpoint did
    warm_memory = stored is not None and diff == ["memory"] and not stored.get("memory")
    if stored is not None and diff and not warm_memory:
        raise PredictorCheckpointError(
            f"{path} holds a different predictor: model keys {diff} differ "
            f"(checkpoint {[stored.get(k) for k in diff]}, this run {[model_config.get(k) for k in diff]}); "
            "use the same model=... and K as the run that wrote it"
        )
    prefix = "predictor."
    weights = {k[len(prefix):]: v for k, v in ckpt["state_dict"].items() if k.startswith(prefix)}
    if not weights:
        raise PredictorCheckpointError(f"{path} has no '{prefix}*' weights: not a retrospect training checkpoint")
    if not warm_memory:
        predictor.load_state_dict(weights)
        return
    missing, unexpected = predictor.load_state_dict(weights, strict=False)
    missing = [k for k in missing if not k.startswith("memory.")]
    if missing or unexpected:
        raise PredictorCheckpointError(f"{path}: its weights do not fit this predictor apart from its memory "
                                       f"(missing {missing}, unexpected {unexpected})")  # fmt: skip
    log.info("warm start from %s: its predictor, with a fresh latent memory of %d steps", path, model_config["memory"])


def with_defaults(model_config: dict) -> dict:
    """``model_config`` with its class's defaults for the options it does not set: a checkpoint written before an
    option existed (e.g. LAformer's ``memory``, 0 = off) holds the same predictor as a config that sets the option to
    its default. The defaults are those of the class's ``Config`` (a predictor built from its config), else of its
    constructor."""
    module, _, name = str(model_config.get("_target_", "")).rpartition(".")
    try:
        cls = getattr(importlib.import_module(module), name)
        schema = getattr(cls, "Config", None)
        if dataclasses.is_dataclass(schema):
            defaults = {f.name: f.default for f in dataclasses.fields(schema) if f.default is not dataclasses.MISSING}
        else:
            params = inspect.signature(cls).parameters.values()
            defaults = {p.name: p.default for p in params if p.default is not inspect.Parameter.empty}
    except (AttributeError, ImportError, ValueError, TypeError):  # no importable class: compare the configs as they are
        return dict(model_config)
    return {**defaults, **model_config}


def checkpoint_epochs(path: str | Path) -> int | None:
    """Epochs the predictor in a checkpoint has trained: its own record, else the epochs of the run that wrote it."""
    ckpt = torch.load(Path(path), map_location="cpu", weights_only=True)
    stored = ckpt.get("predictor_epochs")
    return int(stored) if stored is not None else int(ckpt["epoch"]) + 1
