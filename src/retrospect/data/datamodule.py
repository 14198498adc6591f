"""LightningDataModule: builds the rollout cache once (``prepare_data``), loads it (``setup``), collates batches."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import time
from functools import partial
from pathlib import Path
from typing import Any, Optional

import lightning as L
import numpy as np
import torch
from hydra.utils import instantiate
from lightning.pytorch.overrides.distributed import UnrepeatedDistributedSampler
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader, Dataset, Sampler

from retrospect.config.options import options_config
from retrospect.config.schema import DataConfig
from retrospect.data.batch import collate_rollouts
from retrospect.data.rollout import DiscardCounter, RolloutSpec
from retrospect.data.store import FORMAT_VERSION, RolloutStore, write_store
from retrospect.data.transforms import AgentDropout
from retrospect.errors import CacheError, ConfigValueError, DataSourceError, NoScenariosError, UnknownSplitError

log = logging.getLogger(__name__)
SPLITS = ("train", "val")
#: The splits each Lightning stage reads ("test" is the evaluation command's run on the val split).
STAGE_SPLITS = {"fit": SPLITS, "validate": ("val",), "test": ("val",), "predict": ("val",)}


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str))


def data_source(source: Any, dt: float) -> Any:
    """The scenario source of a data config's ``source`` (its node or a source object), checked to record on the
    data's time grid ``dt`` (the data module, ``retrospect.stream`` and ``retrospect.submit`` read sources so)."""
    config = OmegaConf.to_container(source, resolve=True) if isinstance(source, DictConfig) else source
    source = instantiate(config) if isinstance(config, dict) else config
    source_dt = getattr(source, "dt", None)
    if source_dt is not None and abs(float(source_dt) - float(dt)) > 1e-9:
        raise DataSourceError(f"data.source.dt={source_dt} differs from data.dt={dt}; set data.source.dt: ${{..dt}} in "
                              "the data config")  # fmt: skip
    return source


class EpochShuffleSampler(Sampler[int]):
    """A fresh permutation per epoch drawn from (seed, epoch) alone: resuming from a checkpoint replays exactly the
    order an uninterrupted run would see (Lightning calls ``set_epoch`` on samplers that have it)."""

    def __init__(self, size: int, seed: int):
        self.size, self.seed, self.epoch = size, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return self.size

    def __iter__(self):
        return iter(np.random.default_rng([self.seed, self.epoch]).permutation(self.size).tolist())


class RolloutDataset(Dataset):
    def __init__(self, store: RolloutStore, limit: Optional[int] = None, transform=None):
        self.store, self.transform = store, transform
        self.size = len(store) if limit is None else min(limit, len(store))

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, i: int):
        sample = self.store[i]
        return self.transform(sample) if self.transform is not None else sample


class RolloutDataModule(L.LightningDataModule):
    """Rollout batches of one scenario source, built from a ``DataConfig`` or from its fields as keyword arguments
    (as Hydra instantiates the ``data`` node; a checkpoint's stored ``data_config`` is such a node)."""

    def __init__(self, config: DataConfig | None = None, /, **options: Any):
        super().__init__()
        cfg = self.config = options_config(DataConfig, config, options, "data.")
        self.name, self.dt = cfg.name, cfg.dt
        self.spec = RolloutSpec.of(cfg)
        self.source = data_source(cfg.source, cfg.dt)
        self.cache_dir = Path(cfg.cache_dir)
        self.batch_size, self.eval_batch_size, self.num_workers = cfg.batch_size, cfg.eval_batch_size, cfg.num_workers
        self.pin_memory = cfg.pin_memory
        self.seed = cfg.seed
        self.agent_dropout = AgentDropout.of(cfg)
        self.limit_train, self.limit_val = cfg.limit_train, cfg.limit_val
        self.stores: dict[str, RolloutStore] = {}

    # ---- cache -------------------------------------------------------------------------------------------------
    def cache_key(self) -> str:
        payload = {
            "format": FORMAT_VERSION,
            "name": self.name,
            "dt": self.dt,
            "spec": dataclasses.asdict(self.spec),
            "seed": self.seed,
            "source": self.source.fingerprint(),
        }
        return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def split_dir(self, split: str) -> Path:
        return self.cache_dir / f"{self.name}-{self.cache_key()}" / split

    def build_split(self, split: str) -> RolloutStore:
        """Generate ``split`` from the source and write it to the cache (replacing whatever was there)."""
        discards = DiscardCounter()
        start = time.perf_counter()
        samples = self.source.rollouts(split, self.spec, discards, self.seed)
        try:
            n = write_store(
                self.split_dir(split),
                samples,
                lambda: {
                    "discards": dict(discards),
                    # what a source counts that is not a drop (resampled files, map-free scenes, ...)
                    "source_stats": _jsonable(getattr(self.source, "stats", {})),
                    "spec": dataclasses.asdict(self.spec),
                    "split": split,
                    "build_seconds": time.perf_counter() - start,
                },
            )
        except CacheError:
            if not discards:  # nothing was even tried: the source put no scenario into this split
                raise NoScenariosError(
                    f"data '{self.name}' split '{split}' holds no scenarios (nothing was discarded); check the split "
                    f"settings of data.source (conf/data/{self.name}.yaml) or the files under its root"
                ) from None
            raise NoScenariosError(
                f"data '{self.name}' split '{split}' produced no rollout samples (discarded: {discards.report()}). "
                "Make the source produce longer tracks or shorten data.history / data.future / data.steps."
            ) from None  # the store's "refusing to write an empty store" adds nothing
        store = RolloutStore(self.split_dir(split))
        log.info("built %s/%s: %d samples in %.1f s, discarded %s", self.name, split, n,
                 store.manifest["build_seconds"], discards.report())  # fmt: skip
        return store

    def load_or_build(self, split: str) -> RolloutStore:
        try:
            return RolloutStore(self.split_dir(split))
        except CacheError as e:
            reason = e
        # built outside the except: an error of the build is then reported alone, not chained to "cache missing"
        if self.split_dir(split).exists():
            log.warning("rebuilding %s/%s: %s", self.name, split, reason)
        return self.build_split(split)

    def splits(self, stage: Optional[str] = None) -> tuple[str, ...]:
        """The splits ``stage`` needs ("fit": train and val; "validate" / "test": val); without a stage, those of
        train and val that the source has (the data command on a sample that holds only one split)."""
        available = tuple(getattr(self.source, "splits", SPLITS))
        if stage is None:
            return tuple(s for s in SPLITS if s in available)
        needed = STAGE_SPLITS[stage]
        missing = [s for s in needed if s not in available]
        if missing:
            raise UnknownSplitError(
                f"data '{self.name}' has no split {missing[0]!r} (its source has {available}) but {stage} needs "
                f"{needed}; configure data.source so that it provides {missing[0]!r} (see conf/data/{self.name}.yaml)"
            )
        return needed

    def _stage(self) -> Optional[str]:
        trainer = self.trainer  # set by Lightning when a Trainer uses this module; its fn is fit/validate/test
        return trainer.state.fn.value if trainer is not None and trainer.state.fn is not None else None

    def prepare_data(self) -> None:
        for split in self.splits(self._stage()):
            self.load_or_build(split)

    # ---- lightning ---------------------------------------------------------------------------------------------
    def setup(self, stage: Optional[str] = None) -> None:
        for split in self.splits(stage):
            if split not in self.stores:
                self.stores[split] = self.load_or_build(split)

    def dataset(self, split: str) -> RolloutDataset:
        if split not in self.stores:
            self.stores[split] = self.load_or_build(split)
        if split == "train":
            return RolloutDataset(self.stores[split], self.limit_train)
        transform = self.agent_dropout if self.agent_dropout.p > 0 else None
        return RolloutDataset(self.stores[split], self.limit_val, transform)

    def _loader(self, split: str, shuffle: bool, batch_size: int) -> DataLoader:
        dataset = self.dataset(split)
        # the order follows the training seed (seed_everything), not the data seed. Under DDP Lightning shards it
        # per rank (its DistributedSamplerWrapper forwards set_epoch), so every rank draws from the same permutation
        sampler = EpochShuffleSampler(len(dataset), torch.initial_seed() % 2**32) if shuffle else self._eval_sampler(dataset)
        return DataLoader(
            dataset,
            batch_size=batch_size,
            sampler=sampler,
            num_workers=self.num_workers,
            collate_fn=partial(collate_rollouts, spec=self.spec),
            persistent_workers=self.num_workers > 0,
            pin_memory=self.pin_memory,
        )

    def _eval_sampler(self, dataset: RolloutDataset) -> Optional[Sampler]:
        """Under DDP each rank evaluates every world_size-th scenario, each scenario exactly once: Lightning's own
        DistributedSampler would pad the split with duplicates to an equal share per rank and bias the metrics."""
        trainer = self.trainer
        if trainer is None or trainer.world_size == 1:
            return None
        if len(dataset) < trainer.world_size:
            raise ConfigValueError(f"data '{self.name}' has {len(dataset)} validation scenarios for {trainer.world_size} "
                                   "processes: evaluate with fewer trainer.devices / trainer.num_nodes or more data")  # fmt: skip
        return UnrepeatedDistributedSampler(dataset, num_replicas=trainer.world_size, rank=trainer.global_rank, shuffle=False)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True, self.batch_size)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False, self.eval_batch_size)

    def test_dataloader(self) -> DataLoader:
        return self._loader("val", False, self.eval_batch_size)

    # ---- reporting ---------------------------------------------------------------------------------------------
    def agents_missed(self, split: str = "val") -> dict[str, int]:
        """What the split's OOD agent dropout misses (``AgentDropout.missed``) over the rollouts it evaluates."""
        samples = RolloutDataset(self.stores.get(split) or self.load_or_build(split), self.limit_val)
        return self.agent_dropout.missed(samples[i] for i in range(len(samples)))

    def summary(self) -> dict:
        """Counts per split: samples, discards by reason, mean agents and lane segments per step sample, and what an
        OOD agent dropout of the evaluated split misses."""
        out = {}
        for split in self.splits():
            store = self.stores.get(split) or self.load_or_build(split)
            offsets = store.arrays["agent_offsets"]
            lanes = (np.asarray(store.arrays["step_segments"]) >= 0).sum(-1)
            out[split] = {
                "samples": len(store),
                "discarded": store.discards,
                "source_stats": store.manifest.get("source_stats", {}),
                "agents_per_sample_mean": float(np.diff(offsets).mean()),
                "lanes_per_step_mean": float(lanes.mean()),
                "build_seconds": store.manifest.get("build_seconds"),
                "cache": str(store.directory),
            }
            if split != "train" and self.agent_dropout.p > 0:  # the OOD shift of the evaluated split, counted
                out[split]["agent_dropout"] = {**dataclasses.asdict(self.agent_dropout), **self.agents_missed(split)}
        return out
