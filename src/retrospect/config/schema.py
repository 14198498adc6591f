"""Structured-config schemas: Hydra validates every composed config against these before any work starts.

A typo (``data.rolout_steps=3``) or a wrong type (``data.steps=abc``) fails at composition with Hydra's message.
A value out of range (``data.steps=0``) fails right after, before any work, naming the option and its range: fields
declared with ``ranged(...)`` are checked by ``retrospect.config.validation.validate_config``.
Each scenario source, predictor and head keeps its own schema beside its code (``<module>.CONFIG``); they are
found (``config/registry.py``) and registered here.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from retrospect.config.bounds import Bounds, ranged  # noqa: F401 (Bounds: re-exported for validation)
from retrospect.config.registry import COMPONENT_PACKAGES, config_modules
from retrospect.data.rollout import RolloutSpec
from retrospect.data.transforms import AgentDropoutConfig


@dataclass
class DataConfig(AgentDropoutConfig, RolloutSpec):
    """A data set: the rollout spec (``RolloutSpec``'s fields: history, future, steps, stride, crops, lane sampling;
    timesteps on the source's grid), the agent dropout of its val/test split (``AgentDropoutConfig``), its source and
    how the data module caches and batches it."""

    _target_: str = "retrospect.data.datamodule.RolloutDataModule"
    name: str = MISSING
    dt: float = ranged(gt=0)  # seconds between timesteps
    batch_size: int = ranged(32, ge=1)
    eval_batch_size: int = ranged(64, ge=1)
    num_workers: int = ranged(0, ge=0)
    pin_memory: bool = False  # page-locked batches for faster host-to-GPU copies (trainer=gpu); no effect on CPU
    cache_dir: str = MISSING
    seed: int = 0
    limit_train: Optional[int] = ranged(None, ge=1)  # use only the first N training scenarios (None = all)
    limit_val: Optional[int] = ranged(None, ge=1)
    source: Any = MISSING  # the source's node (its own schema, retrospect.data.sources.*), or a source object


@dataclass
class MetricsConfig:
    """Metric conventions (they differ between the paper, the nuScenes devkit and the Argoverse evaluator)."""

    min_criterion: str = ranged("ADE", choices=("ADE", "FDE"))  # best mode by "ADE" (nuScenes devkit) or "FDE" (Argoverse)
    # miss by final ("FDE", the paper / LAformer) or maximum ("MAXDE", devkit) distance
    miss_criterion: str = ranged("FDE", choices=("FDE", "MAXDE"))
    miss_threshold: float = ranged(2.0, gt=0)


@dataclass
class BufferConfig:
    # which mode enters the buffer: "most_likely" (deployable) or "best" (oracle)
    store: str = ranged("most_likely", choices=("most_likely", "best"))
    detach: bool = True  # False lets gradients flow through the rollout


@dataclass
class SystemConfig:
    head_loss_weight: float = ranged(1.0, ge=0)
    head_trains_predictor: bool = True  # False: the head's loss does not reach the predictor (a clean control)
    predictor_checkpoint: Optional[str] = None  # start the predictor from this trained run's checkpoint
    freeze_predictor: bool = False  # keep the predictor fixed: only the head trains (two-stage recipe)
    figure_every_n_epochs: int = ranged(3, ge=0)  # 0: no figures
    buffer: BufferConfig = field(default_factory=BufferConfig)


@dataclass
class EvalConfig(AgentDropoutConfig):
    """The evaluation's options: the OOD agent dropout (``AgentDropoutConfig``, in place of the data's) and more."""

    blank_buffer: bool = False  # diagnostic: hide the error buffer from the head at every step


@dataclass
class PathsConfig:
    root: str = MISSING
    cache_dir: str = MISSING
    shared_data: str = MISSING
    output_dir: str = MISSING


@dataclass
class TrainConfig:
    """Root of ``train.yaml``: unknown top-level keys and wrong types fail at composition."""

    task_name: str = "train"
    seed: int = 0
    # two stages: the seed of the head's initialisation and data order, while ``seed`` names the frozen predictor's
    # lineage (a record is paired with its baseline by ``seed``); None: ``seed``
    head_seed: Optional[int] = None
    K: int = ranged(5, ge=1)  # modes
    B: int = ranged(6, ge=1)  # error buffer length (rollout steps)
    ckpt_path: Optional[str] = None
    resume: bool = False  # skip the run if its metrics.json exists, continue from its last.ckpt if interrupted
    optimizer: Any = MISSING  # a partial torch optimizer (conf/optimizer/), called with the trainable parameters
    scheduler: Any = field(default_factory=dict)  # a partial torch LR scheduler (conf/scheduler/), {} = none
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    system: SystemConfig = field(default_factory=SystemConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    data: Any = MISSING
    model: Any = MISSING
    head: Any = MISSING
    trainer: Any = MISSING
    logger: Any = field(default_factory=dict)
    callbacks: Any = field(default_factory=dict)


@dataclass
class EvalRootConfig:
    """Root of ``eval.yaml``."""

    task_name: str = "eval"
    seed: int = 0
    ckpt_path: Optional[str] = None  # None: evaluate ``model`` (a predictor with nothing to train) without a head
    split: str = ranged("val", choices=("val",))  # the sources hold train and val; evaluation reads val
    use_training_data_config: bool = True
    K: int = ranged(5, ge=1)  # modes of ``model`` (a checkpoint holds its own)
    model: Any = None  # only without ckpt_path
    eval: EvalConfig = field(default_factory=EvalConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    data: Any = MISSING
    trainer: Any = MISSING
    logger: Any = field(default_factory=dict)


@dataclass
class DataCliConfig:
    """Root of ``data_cli.yaml``."""

    task_name: str = "data"
    seed: int = 0
    plot: Optional[str] = None
    plot_index: int = ranged(0, ge=0)
    rebuild: bool = False
    drivers: Optional[str] = None
    paths: PathsConfig = field(default_factory=PathsConfig)
    data: Any = MISSING


@dataclass
class ProfileConfig:
    """A budget profile of ``retrospect.tables`` (conf/profile/): which sweeps, which seeds, what budgets."""

    name: str = MISSING
    caption: str = ""
    seeds: list = field(default_factory=lambda: [0])
    experiments: list = field(default_factory=list)
    common: list = field(default_factory=list)  # overrides appended to every training job
    overrides: dict = field(default_factory=dict)  # sweep name -> overrides appended to its training jobs
    sweeps: dict = field(default_factory=dict)  # sweep name -> keys replacing those of conf/tables.yaml's sweep
    cores: int = 1  # the cores the jobs share, of any sweeps whose sources are done (each takes its sweep's threads)


@dataclass
class TablesConfig:
    """Root of ``tables.yaml``."""

    stage: str = "all"
    out_dir: str = MISSING  # the runs (checkpoints, logs): not tracked
    results_dir: str = MISSING  # each finished run's small files, tables.md, figures/: tracked
    cores: int = 1  # the cores the jobs share (tables/schedule.py)
    profile: ProfileConfig = field(default_factory=lambda: ProfileConfig())
    sweeps: dict = field(default_factory=dict)  # name -> {train|eval, of, rungs, seeds, into, table, ...}
    paths: PathsConfig = field(default_factory=PathsConfig)


def project_root() -> str:
    """The checkout's root (the folder holding ``conf/``): ``src/retrospect/config`` -> three levels up."""
    return str(Path(__file__).resolve().parents[3])


def register_configs() -> None:
    if not OmegaConf.has_resolver("project_root"):
        OmegaConf.register_new_resolver("project_root", project_root)
    cs = ConfigStore.instance()
    cs.store(group="schema", name="train", node=TrainConfig)
    cs.store(group="schema", name="eval_root", node=EvalRootConfig)
    cs.store(group="schema", name="data_cli", node=DataCliConfig)
    # kept beside its command's code (it imports this module, hence imported here, not at the top)
    cs.store(group="schema", name="stream_root", node=importlib.import_module("retrospect.streaming.config").StreamRootConfig)
    cs.store(group="schema", name="submit_root", node=importlib.import_module("retrospect.submission.config").SubmitRootConfig)
    cs.store(group="schema", name="tables", node=TablesConfig)
    cs.store(group="schema", name="data", node=DataConfig)
    # every source, predictor and head module declares its own schema (config/registry.py finds them)
    for group in COMPONENT_PACKAGES:
        for name, module in config_modules(group).items():
            cs.store(group=f"schema/{group}", name=name, node=module.CONFIG)
