"""The ScenarioNet source: its options (``ScenarioNetSourceConfig``) and the adapter behind the shared loop: which
pickles each split holds, and one pickle -> a Recording on the profile's grid with its targets."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import MISSING

from retrospect.config.options import is_missing
from retrospect.data.rollout import DiscardCounter, RolloutSpec
from retrospect.data.scenario import Recording
from retrospect.data.sources.bad_input import BadPolicy
from retrospect.data.sources.base import RecordingSource, SourceConfig, check_choice, targets_by_type
from retrospect.data.sources.files import existing_folder, file_signature
from retrospect.data.sources.kinematics import VELOCITY_METHOD, whole_multiple
from retrospect.data.sources.lane_maps import crop_lanes, lane_crop_radius
from retrospect.data.sources.scenarionet.description import DescriptionReader
from retrospect.data.sources.scenarionet.pickles import UnsafePickleError, load_scenario_pickle
from retrospect.data.sources.splits import assign_splits
from retrospect.errors import BadFileError, DataSourceError, EmptyFileError, MissingColumnError, SplitError

DEFAULT_LANE_TYPES = ["LANE_SURFACE_STREET", "LANE_FREEWAY", "LANE_SURFACE_UNSTRUCTURE", "LANE_UNKNOWN"]
DEFAULT_SPLIT_FRACTIONS = {"train": 0.8, "val": 0.2}
TARGET_MODES = ("auto", "tracks_to_predict", "objects_of_interest", "vehicles", "agents")
VELOCITY_MODES = ("given", "from_positions")


@dataclass
class ScenarioNetSourceConfig(SourceConfig):
    _target_: str = "retrospect.data.sources.scenarionet.ScenarioNetSource"
    root: str = MISSING  # folder searched recursively for *.pkl (ScenarioNet index pickles are ignored)
    dt: float = 0.5  # profile step in s; must be a whole multiple of the source step (nuScenes 0.1 -> every 5th)
    phase: int = 0  # first source step kept when decimating (0 = nuScenes original keyframes)
    targets: str = "auto"  # auto (tracks_to_predict if any, else vehicles) | tracks_to_predict | ... | agents
    sdc_as_target: bool = False  # whether the ego (metadata.sdc_id) may be a target
    min_target_displacement: float = 0.0  # m over a window's current..future part; less -> target_stationary
    hop: int = 1  # steps between consecutive windows of one target (1 = every sample, like the nuScenes challenge)
    static_objects: bool = False  # keep cones/barriers as OTHER agents
    velocity: str = "given"  # given (state.velocity where present) | from_positions (causal backward differences)
    lane_types: list[str] = field(default_factory=lambda: list(DEFAULT_LANE_TYPES))
    split_dirs: dict[str, str] = field(default_factory=dict)  # split -> subfolder of root holding only that split
    split_lists: dict[str, list[str]] = field(default_factory=dict)  # split -> scenario ids (file stem or id)
    # split -> fraction of the remaining scenarios, by stable hash. MISSING in the schema (a dict default would be
    # merged with, not replaced by, the YAML value); a config built in code without it gets DEFAULT_SPLIT_FRACTIONS
    split_fractions: dict[str, float] = MISSING

    def __post_init__(self) -> None:  # runs for configs built in code, not for the schema Hydra composes
        if is_missing(self.split_fractions):
            self.split_fractions = dict(DEFAULT_SPLIT_FRACTIONS)


CONFIG = ScenarioNetSourceConfig

_INDEX_FILES = {"dataset_summary.pkl", "dataset_mapping.pkl"}


class ScenarioNetSource(RecordingSource):
    """Rollout samples from a folder of ScenarioNet pickles (see the package docstring)."""

    name = "ScenarioNet"
    Config = ScenarioNetSourceConfig
    never_skip = (UnsafePickleError,)  # a refused global is a security problem the user must see

    def __init__(self, config: ScenarioNetSourceConfig | None = None, /, **options: Any) -> None:
        """From a ``ScenarioNetSourceConfig`` or, as Hydra instantiates ``data.source``, from its fields."""
        cfg = self.configure(config, options)
        self.root = existing_folder(cfg.root, lambda folder: BadFileError(
            f"ScenarioNet root {folder} does not exist or is not a folder; set data.source.root to the folder "
            "holding the converted *.pkl files"
        ))
        if not cfg.dt > 0:
            raise DataSourceError(f"data.source.dt={cfg.dt} must be positive")
        self.dt = float(cfg.dt)
        self.phase = int(cfg.phase)
        self.targets = check_choice("targets", cfg.targets, TARGET_MODES)
        self.sdc_as_target = bool(cfg.sdc_as_target)
        self.static_objects = bool(cfg.static_objects)
        self.velocity = check_choice("velocity", cfg.velocity, VELOCITY_MODES)
        self.lane_types = list(DEFAULT_LANE_TYPES if cfg.lane_types is None else cfg.lane_types)
        self.split_dirs = dict(cfg.split_dirs or {})
        self.split_lists = {k: list(v) for k, v in (cfg.split_lists or {}).items()}
        self.split_fractions = dict(DEFAULT_SPLIT_FRACTIONS if cfg.split_fractions is None else cfg.split_fractions)
        self.reader = DescriptionReader(self.static_objects, self.velocity, self.lane_types, self.max_abs_coordinate,
                                        self.stats)  # fmt: skip

        self._files = self._discover()
        names = dict.fromkeys([*self.split_dirs, *self.split_lists, *[k for k, v in self.split_fractions.items() if v > 0]])
        canonical = [s for s in ("train", "val", "test") if s in names]
        self.splits: tuple[str, ...] = tuple(canonical + [s for s in names if s not in canonical])

    # ---- files and splits ---------------------------------------------------------------------------------

    @staticmethod
    def _pickles(folder: Path) -> list[Path]:
        return sorted(p for p in folder.rglob("*.pkl") if p.name not in _INDEX_FILES)

    def _discover(self) -> dict[str, list[Path]]:
        """split -> files. Splits with their own folder take all of it; the rest share the root's other files."""
        out: dict[str, list[Path]] = {}
        own_dirs = set()
        for split, sub in self.split_dirs.items():
            folder = (self.root / sub).resolve()
            if not folder.is_dir():
                raise SplitError(f"split_dirs.{split}: folder {folder} does not exist (root {self.root})")
            out[split] = self._pickles(folder)
            own_dirs.add(folder)
        rest = [p for p in self._pickles(self.root) if not any(d in p.parents for d in own_dirs)]
        shared_splits = {k: v for k, v in self.split_lists.items() if k not in self.split_dirs}
        fractions = {k: v for k, v in self.split_fractions.items() if k not in self.split_dirs}
        if rest and (shared_splits or fractions):
            by_id: dict[str, Path] = {}
            for p in rest:
                if p.stem in by_id:
                    raise SplitError(f"two scenario files with the same name {p.stem!r}: {by_id[p.stem]} and {p}")
                by_id[p.stem] = p
            # list entries may use the file stem or the ScenarioNet id (sd_<dataset>_<version>_<id>.pkl -> <id>)
            alias = {}
            for stem in by_id:
                alias[stem] = stem
                alias.setdefault(stem.rsplit("_", 1)[-1], stem)
            lists = {}
            for split, names in shared_splits.items():
                unknown = [n for n in names if n not in alias]
                if unknown:
                    raise SplitError(
                        f"split_lists.{split} names scenarios not under {self.root}: {unknown[:5]}; use file stems "
                        "or scenario ids"
                    )
                lists[split] = [alias[n] for n in names]
            assignment = assign_splits(sorted(by_id), lists, fractions, str(self.root))
            for stem in sorted(by_id):
                if stem in assignment:
                    out.setdefault(assignment[stem], []).append(by_id[stem])
        return out

    def files(self, split: str) -> list[Path]:
        self.check_split(split)
        return list(self._files.get(split, []))

    def items(self, split: str) -> list[Path]:
        return self.files(split)

    def fingerprint(self) -> dict:
        return {
            "source": "scenarionet",
            "root": str(self.root),
            "files": {s: [file_signature(p) for p in self._files.get(s, [])] for s in self.splits},
            "dt": self.dt,
            "phase": self.phase,
            "targets": self.targets,
            "sdc_as_target": self.sdc_as_target,
            "static_objects": self.static_objects,
            "velocity": self.velocity,
            "velocity_method": VELOCITY_METHOD,  # how missing / from_positions velocities are derived
            "lane_types": self.lane_types,
            **self.shared_settings(),
        }

    # ---- reading ------------------------------------------------------------------------------------------

    def load(self, item: Path, discards: DiscardCounter, spec: RolloutSpec | None) -> tuple[Recording, list[int]]:
        return self.load_recording(item, discards, spec)

    def load_recording(
        self, path: Path, discards: DiscardCounter | None = None, spec: RolloutSpec | None = None
    ) -> tuple[Recording, list[int]]:
        """One pickle -> (Recording on the profile's grid, target agent indices). ``spec`` only crops lanes."""
        discards = DiscardCounter() if discards is None else discards
        bad_track = BadPolicy(self.on_bad_input, discards, "bad_track")
        data = load_scenario_pickle(path)
        for key in ("tracks", "metadata", "map_features"):
            if key not in data:
                raise MissingColumnError(f"{path}: missing top-level key {key!r} (keys: {sorted(data)[:10]})")
        meta = data["metadata"]
        if not isinstance(meta, dict) or not isinstance(data["tracks"], dict):
            raise BadFileError(f"{path}: 'metadata' and 'tracks' must be dicts")
        if not data["tracks"]:
            raise EmptyFileError(f"{path}: 'tracks' is empty; the scenario has no agents")
        src_dt, n_src = self.reader.timing(path, data)
        k = whole_multiple(self.dt, src_dt, tolerance=1e-3)
        if k is None:
            raise BadFileError(
                f"{path}: profile dt {self.dt} s is not a whole multiple of the source step {src_dt} s; "
                f"choose data.dt as k * {src_dt}"
            )
        if not 0 <= self.phase < k:
            raise DataSourceError(f"data.source.phase={self.phase} must be in 0..{k - 1} for dt {self.dt} / {src_dt}")
        keep = np.arange(self.phase, n_src, k)

        sdc = str(meta.get("sdc_id", ""))
        ids, types, pos, yaw, vel, valid, sizes = [], [], [], [], [], [], []
        for tid, track in data["tracks"].items():
            tid = str(tid)
            parsed = self.reader.track(path, tid, track, n_src, src_dt, bad_track)
            if parsed is None:
                continue
            a_type, p, h, v, ok, size = parsed
            ok = ok[keep]
            if not ok.any():
                self.stats["track_without_samples_on_grid"] += 1
                continue
            ids.append(tid)
            types.append(int(a_type))
            pos.append(np.where(ok[:, None], p[keep], 0.0))
            yaw.append(np.where(ok, h[keep], 0.0))
            vel.append(np.where(ok[:, None], v[keep], 0.0))
            valid.append(ok)
            sizes.append(size)

        lanes = self.reader.lanes(path, data["map_features"], bad_track)
        t = len(keep)
        a = len(ids)
        positions = np.stack(pos) if a else np.zeros((0, t, 2))
        valid_arr = np.stack(valid) if a else np.zeros((0, t), bool)
        if spec is not None and len(lanes):
            lanes = crop_lanes(lanes, positions[valid_arr], lane_crop_radius(spec))
        recording = Recording(
            source_id=f"scenarionet/{path.stem}",
            dt=self.dt,
            positions=positions.astype(np.float64),
            headings=(np.stack(yaw) if a else np.zeros((0, t))).astype(np.float64),
            velocities=(np.stack(vel) if a else np.zeros((0, t, 2))).astype(np.float64),
            valid=valid_arr,
            sizes=(np.stack(sizes) if a else np.zeros((0, 2))).astype(np.float32),
            types=np.asarray(types, np.int64),
            agent_ids=ids,
            lanes=lanes,
        )
        return recording, self._targets(path, meta, recording, sdc, discards)


    def _targets(self, path: Path, meta: dict, rec: Recording, sdc: str, discards: DiscardCounter) -> list[int]:
        index = {aid: i for i, aid in enumerate(rec.agent_ids)}
        mode = self.targets
        listed: list[str] | None = None
        if mode in ("auto", "tracks_to_predict"):
            ttp = meta.get("tracks_to_predict") or {}
            listed = [str(k) for k in (ttp.keys() if isinstance(ttp, dict) else ttp)]
            if mode == "auto" and not listed:
                listed = None  # fall back to vehicles
        elif mode == "objects_of_interest":
            listed = [str(k) for k in (meta.get("objects_of_interest") or [])]
        if listed is not None:
            out = []
            for tid in listed:
                if tid not in index:
                    discards["target_track_missing"] += 1  # listed but skipped as bad/static or absent
                    continue
                if tid == sdc and not self.sdc_as_target:
                    continue
                out.append(index[tid])
            return out
        return [i for i in targets_by_type(rec.types, vehicles_only=mode in ("auto", "vehicles"))
                if self.sdc_as_target or rec.agent_ids[i] != sdc]
