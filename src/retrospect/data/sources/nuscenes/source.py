"""The nuScenes source: its options (``NuScenesSourceConfig``), the files it checks, the challenge tokens of each split
and one rollout per token (see the package docstring)."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import MISSING

from retrospect.config.options import is_missing
from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec, build_rollout
from retrospect.data.scenario import LaneMap, Recording, Scenario
from retrospect.data.sources.bad_input import BadPolicy
from retrospect.data.sources.base import RecordingSource, SourceConfig, check_choice
from retrospect.data.sources.files import file_signature
from retrospect.data.sources.kinematics import VELOCITY_METHOD, coordinate_problem
from retrospect.data.sources.lane_maps import LaneIndex, lane_crop_radius, lane_turn_direction, lanes_from_lists
from retrospect.data.sources.nuscenes.devkit import import_devkit
from retrospect.data.sources.nuscenes.scenes import SceneReader, SceneTable, SceneTokens
from retrospect.errors import BadFileError, CorruptFileError, DataSourceError, SplitError

log = logging.getLogger(__name__)


class NuScenesFileMissingError(BadFileError):
    """A nuScenes table, map or split file is not where the configuration says."""


#: Tables ``NuScenes()`` loads (all must exist in ``<dataroot>/<version>/``).
TABLES = ("category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor", "ego_pose", "log",
          "scene", "sample", "sample_data", "sample_annotation", "map")
CHALLENGE_SPLITS = ("train", "train_val", "val", "mini_train", "mini_val")
KEYFRAME_DT = 0.5  # nuScenes annotations are 2 Hz keyframes
DEFAULT_CHALLENGE_SPLITS = {"train": "train", "val": "val"}  # the paper's


@dataclass
class NuScenesSourceConfig(SourceConfig):
    _target_: str = "retrospect.data.sources.nuscenes.NuScenesSource"
    dataroot: str = MISSING  # folder with <version>/ and maps/ (as the devkit expects)
    version: str = "v1.0-trainval"  # v1.0-trainval | v1.0-mini
    dt: float = 0.5  # must be the keyframe step 0.5 s (interpolate ``${..dt}`` from the data profile)
    # our split name -> challenge split (train, train_val, val, mini_train, mini_val). The paper: train / val.
    # (MISSING in the schema: a dict default would be merged with, not replaced by, the YAML value; a config built
    # in code without it gets DEFAULT_CHALLENGE_SPLITS)
    challenge_splits: dict[str, str] = MISSING
    token_step: str = "last"  # the challenge token is the current time of the last (or first) rollout step
    map: bool = True  # lanes from the map expansion (maps/expansion/<location>.json, v1.3)
    on_missing_map: str = "error"  # error | map_free (a location without expansion gets no lanes, counted)
    lane_resolution: float = 1.0  # m between discretised lane points
    static_objects: bool = False  # movable_object.* / static_object.* as OTHER agents
    max_sample_gap: float = 0.75  # s; a larger gap between consecutive samples in a rollout discards it
    max_abs_coordinate: float = 1.0e5  # m; nuScenes maps are a few km wide

    def __post_init__(self) -> None:  # runs for configs built in code, not for the schema Hydra composes
        if is_missing(self.challenge_splits):
            self.challenge_splits = dict(DEFAULT_CHALLENGE_SPLITS)


CONFIG = NuScenesSourceConfig


class NuScenesSource(RecordingSource):
    """Rollout samples of the nuScenes prediction challenge (see module docstring).

    Items are scenes: ``load`` builds the scene's table of all annotated agents (checked like every source's
    recordings), ``cut`` makes one rollout per challenge token of the scene.
    """

    name = "nuScenes"
    Config = NuScenesSourceConfig
    def __init__(self, config: NuScenesSourceConfig | None = None, /, **options: Any) -> None:
        """From a ``NuScenesSourceConfig`` or, as Hydra instantiates ``data.source``, from its fields."""
        cfg = self.configure(config, options)
        self.dataroot = Path(cfg.dataroot).expanduser().resolve()
        self.version = str(cfg.version)
        if abs(float(cfg.dt) - KEYFRAME_DT) > 1e-6:
            raise DataSourceError(
                f"nuScenes annotations are 2 Hz keyframes: data.dt must be {KEYFRAME_DT}, got {cfg.dt} (set dt: 0.5 "
                "and count history/future/stride in samples)"
            )
        self.dt = KEYFRAME_DT
        challenge_splits = DEFAULT_CHALLENGE_SPLITS if cfg.challenge_splits is None else cfg.challenge_splits
        self.challenge_splits = dict(challenge_splits)
        for ours, theirs in self.challenge_splits.items():
            if theirs not in CHALLENGE_SPLITS:
                raise SplitError(
                    f"challenge_splits.{ours}={theirs!r} is not a prediction challenge split {CHALLENGE_SPLITS}"
                )
            if theirs.startswith("mini") != self.version.endswith("mini"):
                raise SplitError(
                    f"challenge split {theirs!r} does not belong to version {self.version!r}: use mini_train/mini_val "
                    "with v1.0-mini and train/train_val/val with v1.0-trainval"
                )
        self.token_step = check_choice("token_step", cfg.token_step, ("last", "first"))
        self.map = bool(cfg.map)
        self.on_missing_map = check_choice("on_missing_map", cfg.on_missing_map, ("error", "map_free"))
        if not cfg.lane_resolution > 0:
            raise DataSourceError(f"lane_resolution={cfg.lane_resolution} must be positive")
        self.lane_resolution = float(cfg.lane_resolution)
        self.static_objects = bool(cfg.static_objects)
        self.max_sample_gap = float(cfg.max_sample_gap)
        self.splits: tuple[str, ...] = tuple(self.challenge_splits)
        self._table: SceneTable | None = None  # the table of the scene ``load`` built last

        self._locations = self._check_files()
        self._devkit: dict[str, Any] | None = None
        self._nusc: Any = None
        self._helper: Any = None
        self._scenes: SceneReader | None = None  # once the devkit is loaded
        self._lanes: dict[str, tuple[LaneMap, LaneIndex] | None] = {}

    # ---- files ----------------------------------------------------------------------------------------------

    def _missing(self, path: Path, what: str) -> NuScenesFileMissingError:
        return NuScenesFileMissingError(
            f"nuScenes {what} not found: looked for {path} (dataroot={self.dataroot}, version={self.version}). "
            "Set data.source.dataroot to the folder holding <version>/ and maps/, and data.source.version to the "
            "installed version; the map expansion (v1.3) and prediction_scenes.json come with the nuScenes "
            "map-expansion and prediction downloads"
        )

    def _read_json(self, path: Path) -> Any:
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise CorruptFileError(f"{path}: unreadable JSON ({type(e).__name__}: {e}); re-download it") from e

    def _check_files(self) -> list[str]:
        """Check everything the devkit will open; return the locations of the logs."""
        if not self.dataroot.is_dir():
            raise self._missing(self.dataroot, "dataroot folder")
        for table in TABLES:
            path = self.dataroot / self.version / f"{table}.json"
            if not path.is_file():
                raise self._missing(path, f"table {table}.json")
        split_file = self.dataroot / "maps" / "prediction" / "prediction_scenes.json"
        if not split_file.is_file():
            raise self._missing(split_file, "prediction split file")
        maps = self._read_json(self.dataroot / self.version / "map.json")
        for i, rec in enumerate(maps):
            if not isinstance(rec, dict) or "filename" not in rec:
                raise BadFileError(f"{self.dataroot / self.version / 'map.json'}: row {i} has no 'filename'")
            if not (self.dataroot / rec["filename"]).is_file():
                raise self._missing(self.dataroot / rec["filename"], "semantic prior map (map table)")
        logs = self._read_json(self.dataroot / self.version / "log.json")
        locations = sorted({str(r.get("location", "")) for r in logs})
        if self.map and self.on_missing_map == "error":
            for loc in locations:
                path = self._expansion(loc)
                if not path.is_file():
                    raise self._missing(path, f"map expansion for location {loc!r}")
        return locations

    def _expansion(self, location: str) -> Path:
        return self.dataroot / "maps" / "expansion" / f"{location}.json"

    def fingerprint(self) -> dict:
        files = [self.dataroot / self.version / f"{t}.json" for t in ("sample", "sample_annotation", "instance",
                                                                          "scene", "log", "category")]
        files.append(self.dataroot / "maps" / "prediction" / "prediction_scenes.json")
        if self.map:
            files += [self._expansion(loc) for loc in self._locations if self._expansion(loc).is_file()]
        return {
            "source": "nuscenes",
            "dataroot": str(self.dataroot),
            "version": self.version,
            "files": [file_signature(p) for p in files],
            "challenge_splits": self.challenge_splits,
            "token_step": self.token_step,
            "map": self.map,
            "on_missing_map": self.on_missing_map,
            "lane_resolution": self.lane_resolution,
            "static_objects": self.static_objects,
            "max_sample_gap": self.max_sample_gap,
            "velocity": VELOCITY_METHOD,
            **self.shared_settings(),
        }

    # ---- devkit ---------------------------------------------------------------------------------------------

    def _load(self) -> None:
        if self._nusc is not None:
            return
        self._devkit = import_devkit()
        log.info("loading nuScenes %s from %s (v1.0-trainval needs several GB of RAM)", self.version, self.dataroot)
        try:
            nusc = self._devkit["NuScenes"](version=self.version, dataroot=str(self.dataroot), verbose=False)
            helper = self._devkit["PredictHelper"](nusc)
        except (ValueError, KeyError, TypeError, AssertionError, IndexError) as e:
            # json.JSONDecodeError is a ValueError; a record missing a key the devkit indexes is a KeyError
            what = f"missing key {e.args[0]!r} in a record" if isinstance(e, KeyError) else f"{type(e).__name__}: {e}"
            raise BadFileError(
                f"the nuScenes devkit could not load the tables in {self.dataroot / self.version} ({what}); a table is "
                "truncated or not in the nuScenes schema: re-download the metadata"
            ) from e
        self._nusc, self._helper = nusc, helper
        self._scenes = SceneReader(nusc, helper, self.dataroot / self.version / "sample_annotation.json",
                                   self.static_objects, self.max_abs_coordinate, self.stats)  # fmt: skip

    def tokens(self, split: str) -> list[str]:
        """The challenge split's ``"<instance>_<sample>"`` tokens, in the devkit's order."""
        self.check_split(split)
        self._load()
        assert self._devkit is not None
        return list(self._devkit["get_prediction_challenge_split"](self.challenge_splits[split], str(self.dataroot)))

    def _location_lanes(self, location: str) -> tuple[LaneMap, LaneIndex] | None:
        if location in self._lanes:
            return self._lanes[location]
        result = None
        path = self._expansion(location)
        if self.map and path.is_file():
            assert self._devkit is not None
            try:
                nmap = self._devkit["NuScenesMap"](dataroot=str(self.dataroot), map_name=location)
            except Exception as e:  # the devkit raises bare Exception/KeyError/AssertionError on bad files
                raise BadFileError(f"{path}: the devkit could not load this map expansion ({type(e).__name__}: {e}); "
                                   "it must be map expansion v1.3") from e
            tokens = [r["token"] for r in nmap.lane] + [r["token"] for r in nmap.lane_connector]
            connectors = {r["token"] for r in nmap.lane_connector}
            poses = nmap.discretize_lanes(tokens, self.lane_resolution)
            lines, attrs, ids = [], [], []
            for t in tokens:
                pts = np.asarray(poses.get(t, []), np.float64).reshape(-1, 3)[:, :2]
                if len(pts) < 2 or coordinate_problem(pts, self.max_abs_coordinate):
                    self.stats["lane_without_valid_arcline_path"] += 1
                    continue
                lines.append(pts)
                attrs.append([float(t in connectors), 0.0, float(lane_turn_direction(pts))])
                ids.append(t)
            lanes = lanes_from_lists(lines, attrs, ids)
            result = (lanes, LaneIndex(lanes))
        self._lanes[location] = result
        return result

    # ---- rollouts -------------------------------------------------------------------------------------------

    def items(self, split: str) -> list[SceneTokens]:
        """The split's scenes with their tokens: runs of consecutive tokens of one scene (the devkit groups them)."""
        tokens = self.tokens(split)
        nusc = self._nusc
        known = {rec["token"] for rec in nusc.sample}
        missing = [tok for tok in tokens if tok.split("_", 1)[-1] not in known]
        if missing:
            raise SplitError(
                f"{len(missing)} of {len(tokens)} tokens of challenge split {self.challenge_splits[split]!r} refer to "
                f"samples not in {self.version} (e.g. {missing[0]}); use the version that contains that split"
            )
        runs: list[tuple[str, list[str]]] = []
        for tok in tokens:
            scene = nusc.get("sample", tok.split("_", 1)[1])["scene_token"]
            if not runs or runs[-1][0] != scene:
                runs.append((scene, []))
            runs[-1][1].append(tok)
        return [SceneTokens(scene, tuple(toks)) for scene, toks in runs]

    def describe(self, item: SceneTokens) -> str:
        return f"{self.dataroot / self.version / 'sample_annotation.json'} (scene {item.scene})"

    def load(self, item: SceneTokens, discards: DiscardCounter, spec: RolloutSpec | None) -> tuple[Recording, list[int]]:
        """The scene's agents on its sample grid; the targets are the instances its tokens name."""
        table = self._table = self._scenes.table(item.scene, BadPolicy(self.on_bad_input, discards, "bad_track"))
        recording = Recording(
            source_id=f"nuscenes/{item.scene}", dt=self.dt, positions=table.positions, headings=table.headings,
            velocities=table.velocities, valid=table.valid, sizes=table.sizes, types=table.types,
            agent_ids=list(table.instances),
        )  # fmt: skip
        named = {tok.split("_", 1)[0] for tok in item.tokens}
        return recording, [i for i, inst in enumerate(table.instances) if inst in named]

    def cut(self, item: SceneTokens, recording: Recording, targets: list[int], spec: RolloutSpec,
            discards: DiscardCounter) -> Iterator[RolloutSample]:  # fmt: skip
        """One rollout per token of the scene, in the split's order."""
        assert self._table is not None
        rows = {inst: i for i, inst in enumerate(recording.agent_ids)}
        for tok in item.tokens:
            inst, sample = tok.split("_", 1)
            result = self._rollout(tok, inst, sample, self._table, recording, rows, spec)
            if isinstance(result, str):
                discards[result] += 1
            else:
                yield result

    def _rollout(self, tok: str, inst: str, sample: str, table: SceneTable, recording: Recording,
                 rows: dict[str, int], spec: RolloutSpec) -> RolloutSample | str:  # fmt: skip
        if inst in table.bad or (inst in table.row and inst not in rows):  # dropped by the skip policy
            return "target_bad_track"
        if inst not in rows:
            return "target_not_an_agent"  # a static-object token (not in the challenge, but possible in custom lists)
        w = spec.window
        anchor = spec.current_index(spec.steps - 1 if self.token_step == "last" else 0)
        col = table.index[sample]
        need_past = anchor - spec.history  # samples between the first step's current time and the token
        need_future = w - 1 - anchor
        t = len(table.samples)
        if col - need_past < 0:
            return "token_too_close_to_scene_start"
        if col + need_future > t - 1:
            return "token_too_close_to_scene_end"
        # The devkit's own iteration: at most 2*seconds annotations within seconds + 0.15 s.
        helper = self._helper
        past = helper.get_past_for_agent(inst, sample, need_past * self.dt, in_agent_frame=False) if need_past else []
        future = helper.get_future_for_agent(inst, sample, need_future * self.dt, in_agent_frame=False)
        if len(past) < need_past or len(future) < need_future:
            return "target_not_tracked_for_rollout"
        start = col - anchor
        lo, hi = max(start, 0), min(start + w, t)
        if (np.diff(table.times[lo:hi]) > self.max_sample_gap).any():
            return "sample_gap"
        pad = (lo - start, start + w - hi)
        sl = slice(lo, hi)
        present = recording.valid[:, sl].any(1)
        target_row = rows[inst]
        keep = np.flatnonzero(present)
        target = int(np.searchsorted(keep, target_row))

        def window(arr: np.ndarray) -> np.ndarray:
            widths = [(0, 0), pad] + [(0, 0)] * (arr.ndim - 2)
            return np.pad(arr[keep, sl], widths)

        r = spec.steps
        current = [start + spec.current_index(k) for k in range(r)]
        lanes = LaneMap.empty()
        loc_lanes = self._location_lanes(table.location) if self.map else None
        if loc_lanes is not None:
            _, index = loc_lanes
            lanes = index.near(recording.positions[target_row, current], lane_crop_radius(spec))
        elif self.map:
            self.stats[f"map_free:{table.location}"] += 1
        scenario = Scenario(
            source_id=f"nuscenes/{tok}",
            dt=self.dt,
            positions=window(recording.positions),
            headings=window(recording.headings),
            velocities=window(recording.velocities),
            valid=window(recording.valid),
            sizes=recording.sizes[keep],
            types=recording.types[keep],
            agent_ids=[recording.agent_ids[i] for i in keep],
            lanes=lanes,
            target=target,
        )
        return build_rollout(scenario, spec)
