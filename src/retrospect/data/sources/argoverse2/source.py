"""The Argoverse 2 source: its options (``Argoverse2SourceConfig``) and what both formats share (splits, items,
vector maps, the cache key). ``Argoverse2Source(...)`` builds the class of its ``format``: ``ForecastingSource``
(``forecasting.py``) or ``SensorLogSource`` (``sensor.py``)."""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from omegaconf import MISSING

from retrospect.config.options import is_missing
from retrospect.data.rollout import DiscardCounter, RolloutSpec
from retrospect.data.scenario import LaneMap, Recording
from retrospect.data.sources.argoverse2.api import import_av2
from retrospect.data.sources.bad_input import BadPolicy
from retrospect.data.sources.base import RecordingSource, SourceConfig, check_choice, targets_by_type
from retrospect.data.sources.files import existing_folder, file_signature
from retrospect.data.sources.kinematics import coordinate_problem, whole_multiple
from retrospect.data.sources.lane_maps import lane_turn_direction, lanes_from_lists
from retrospect.data.sources.splits import assign_splits
from retrospect.errors import BadFileError, DataSourceError, SplitError

TARGET_MODES = ("focal", "scored", "vehicles", "agents")
SOURCE_DT = 0.1  # both AV2 data sets are annotated at 10 Hz
DEFAULT_SPLIT_DIRS = {"train": "train", "val": "val"}  # the official layout


@dataclass
class Argoverse2SourceConfig(SourceConfig):
    _target_: str = "retrospect.data.sources.argoverse2.Argoverse2Source"
    root: str = MISSING  # motion_forecasting/ (holding train/ val/ test/) or the sensor data set root
    format: str = "forecasting"  # forecasting | sensor
    dt: float = 0.1  # profile step (interpolate ${..dt}); a whole multiple of 0.1 s
    phase: int = 0  # first 10 Hz step kept when dt > 0.1
    # split -> folder under root ("." = root). MISSING in the schema (a dict default would be merged with the YAML's);
    # a config built in code without it gets DEFAULT_SPLIT_DIRS
    split_dirs: dict[str, str] = MISSING
    split_lists: dict[str, list[str]] = field(default_factory=dict)  # split -> scenario/log ids (subset of its dir)
    targets: str = "focal"  # focal | scored (focal + scored) | vehicles | agents (the last two for sensor logs)
    hop: int | None = None  # steps between windows of one target (None: one window per target, where it starts)
    min_target_displacement: float = 0.0  # m over a window's current..future part; less -> target_stationary
    static_objects: bool = False  # static / background / construction objects (and parked bicycles) as OTHER
    lane_types: list[str] = field(default_factory=lambda: ["VEHICLE", "BUS", "BIKE"])
    include_ego: bool = True  # sensor: add the ego from the pose table when there is no EGO_VEHICLE track
    ego_size: list[float] = field(default_factory=lambda: [4.87, 1.85])  # length, width (m) of the AV2 ego car

    def __post_init__(self) -> None:  # runs for configs built in code, not for the schema Hydra composes
        if is_missing(self.split_dirs):
            self.split_dirs = dict(DEFAULT_SPLIT_DIRS)


CONFIG = Argoverse2SourceConfig


class Argoverse2Source(RecordingSource):
    """Rollout samples from Argoverse 2 forecasting scenarios or sensor logs (see the package docstring). A subclass
    per ``format`` (``class ...(Argoverse2Source, format="...")``) finds its items and reads one."""

    name = "Argoverse 2"
    Config = Argoverse2SourceConfig
    formats: ClassVar[dict[str, type["Argoverse2Source"]]] = {}

    def __init_subclass__(cls, format: str, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        Argoverse2Source.formats[format] = cls

    def __new__(cls, config: Argoverse2SourceConfig | None = None, /, **options: Any) -> "Argoverse2Source":
        if cls is Argoverse2Source:  # the class of the format the options name
            fmt = options.get("format", config.format if config is not None else Argoverse2SourceConfig.format)
            cls = Argoverse2Source.formats[check_choice("format", fmt, tuple(Argoverse2Source.formats))]
        return super().__new__(cls)

    def __init__(self, config: Argoverse2SourceConfig | None = None, /, **options: Any) -> None:
        """From an ``Argoverse2SourceConfig`` or, as Hydra instantiates ``data.source``, from its fields."""
        cfg = self.configure(config, options)
        self.root = existing_folder(cfg.root, lambda folder: BadFileError(
            f"Argoverse 2 root {folder} does not exist or is not a folder; set data.source.root to the "
            "motion_forecasting (or sensor) folder of the data set"
        ))
        self.format = check_choice("format", cfg.format, tuple(Argoverse2Source.formats))
        k = whole_multiple(float(cfg.dt), SOURCE_DT)
        if k is None:
            raise DataSourceError(f"data.source.dt={cfg.dt} must be a whole multiple of Argoverse 2's step {SOURCE_DT} s")
        self.k = k
        if not 0 <= int(cfg.phase) < self.k:
            raise DataSourceError(f"data.source.phase={cfg.phase} must be in 0..{self.k - 1} for dt={cfg.dt}")
        self.dt = float(cfg.dt)
        self.phase = int(cfg.phase)
        self.split_dirs = dict(DEFAULT_SPLIT_DIRS if cfg.split_dirs is None else cfg.split_dirs)
        self.split_lists = {k: list(v) for k, v in (cfg.split_lists or {}).items()}
        unknown = set(self.split_lists) - set(self.split_dirs)
        if unknown:
            raise SplitError(f"split_lists has splits {sorted(unknown)} that have no entry in split_dirs")
        self.targets = check_choice("targets", cfg.targets, TARGET_MODES)
        if self.format == "sensor" and self.targets in ("focal", "scored"):
            raise DataSourceError("sensor logs have no focal/scored tracks: set targets to vehicles or agents")
        self.static_objects = bool(cfg.static_objects)
        self.lane_types = list(["VEHICLE", "BUS", "BIKE"] if cfg.lane_types is None else cfg.lane_types)
        self.include_ego = bool(cfg.include_ego)
        self.ego_size = tuple(float(v) for v in (cfg.ego_size or [4.87, 1.85]))
        self.splits: tuple[str, ...] = tuple(self.split_dirs)
        self._av2: dict[str, Any] | None = None
        self._items: dict[str, list[Path]] = {}

    # ---- what a format implements ---------------------------------------------------------------------------

    @abstractmethod
    def find_items(self, folder: Path) -> list[Path]:
        """The scenario or log folders in a split's ``folder``."""

    @abstractmethod
    def read(self, item: Path, bad: BadPolicy) -> tuple[Recording, list[int]]:
        """One scenario / log folder -> (Recording on the profile's grid, target agent indices)."""

    def format_settings(self) -> dict:
        """What besides the shared settings keys a format's cache."""
        return {}

    # ---- files and splits -----------------------------------------------------------------------------------

    def _api(self) -> dict[str, Any]:
        if self._av2 is None:
            self._av2 = import_av2()
        return self._av2

    def items(self, split: str) -> list[Path]:
        """Scenario folders (forecasting) or log folders (sensor) of ``split``, sorted by id."""
        self.check_split(split)
        if split in self._items:
            return self._items[split]
        folder = (self.root / self.split_dirs[split]).resolve()
        if not folder.is_dir():
            raise SplitError(
                f"split {split!r}: folder {folder} does not exist (root {self.root}, split_dirs.{split}="
                f"{self.split_dirs[split]!r}); the official layout is <root>/train, <root>/val, <root>/test"
            )
        found = self.find_items(folder)
        by_id = {p.name: p for p in found}
        if split in self.split_lists:
            chosen = assign_splits(sorted(by_id), {split: self.split_lists[split]}, {}, str(folder))
            by_id = {i: p for i, p in by_id.items() if chosen.get(i) == split}
        self._items[split] = [by_id[i] for i in sorted(by_id)]
        return self._items[split]

    def fingerprint(self) -> dict:
        files: dict[str, list[dict]] = {}
        for split in self.splits:
            try:
                items = self.items(split)
            except SplitError:
                items = []
            files[split] = [file_signature(p) for d in items for p in sorted(d.rglob("*")) if p.is_file()]
        return {
            "source": "argoverse2",
            "root": str(self.root),
            "format": self.format,
            "files": files,
            "dt": self.dt,
            "phase": self.phase,
            "split_lists": self.split_lists,
            "targets": self.targets,
            "static_objects": self.static_objects,
            "lane_types": self.lane_types,
            "include_ego": self.include_ego,
            "ego_size": list(self.ego_size),
            **self.format_settings(),
            **self.shared_settings(),
        }

    # ---- rollouts -------------------------------------------------------------------------------------------

    def load(self, item: Path, discards: DiscardCounter, spec: RolloutSpec | None) -> tuple[Recording, list[int]]:
        return self.load_recording(item, discards)

    def load_recording(self, item: Path, discards: DiscardCounter | None = None) -> tuple[Recording, list[int]]:
        """One scenario/log folder -> (Recording on the profile's grid, target agent indices)."""
        discards = DiscardCounter() if discards is None else discards
        return self.read(item, BadPolicy(self.on_bad_input, discards, "bad_track"))

    def _by_type(self, rec: Recording) -> list[int]:
        return targets_by_type(rec.types, vehicles_only=self.targets == "vehicles")

    # ---- map ------------------------------------------------------------------------------------------------

    def _lanes(self, folder: Path, scenario_id: str | None) -> LaneMap:
        files = sorted(folder.glob("log_map_archive_*.json"))
        if scenario_id is not None and len(files) > 1:
            files = [f for f in files if scenario_id in f.name] or files
        if len(files) != 1:
            raise BadFileError(f"{folder}: expected one log_map_archive_*.json vector map, found {len(files)}")
        path = files[0]
        try:
            static_map = self._api()["ArgoverseStaticMap"].from_json(path)
        except Exception as e:  # json errors, KeyError on a missing key, ValueError on unknown enums
            raise BadFileError(f"{path}: not a readable AV2 vector map ({type(e).__name__}: {e})") from e
        lines, attrs, ids = [], [], []
        wanted = set(self.lane_types)
        for lane_id, seg in sorted(static_map.vector_lane_segments.items()):
            if seg.lane_type.value not in wanted:
                continue
            line = np.asarray(static_map.get_lane_segment_centerline(lane_id), np.float64)[:, :2]
            if coordinate_problem(line, self.max_abs_coordinate) or len(line) < 2:
                raise BadFileError(f"{path}: lane segment {lane_id} has a non-finite, absurd or degenerate centerline")
            lines.append(line)
            attrs.append([float(seg.is_intersection), 0.0, float(lane_turn_direction(line))])
            ids.append(str(lane_id))
        return lanes_from_lists(lines, attrs, ids)
