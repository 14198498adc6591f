"""Argoverse 2 motion forecasting scenarios: one folder per scenario with ``scenario_<id>.parquet`` (read with the
official ``load_argoverse_scenario_parquet``) and its ``log_map_archive_<id>.json``. 11 s at 10 Hz (50 observed +
60 future steps); the focal track (category 3) is the target (``targets: scored`` adds the scored tracks).
Velocities are the file's ``velocity_x/y``, passed through (see the package docstring)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from retrospect.data.scenario import AgentType, Recording
from retrospect.data.sources.argoverse2.source import SOURCE_DT, Argoverse2Source
from retrospect.data.sources.bad_input import BadPolicy
from retrospect.data.sources.files import numeric_array
from retrospect.data.sources.kinematics import coordinate_problem, first_bad_step
from retrospect.errors import BadFileError, BadRecordError, CorruptFileError, EmptyFileError, MissingColumnError

#: Motion-forecasting ``object_type`` -> AgentType; None = static object (not an agent unless ``static_objects``).
FORECASTING_TYPES: dict[str, AgentType | None] = {
    "vehicle": AgentType.VEHICLE,
    "bus": AgentType.VEHICLE,
    "pedestrian": AgentType.PEDESTRIAN,
    "motorcyclist": AgentType.CYCLIST,
    "cyclist": AgentType.CYCLIST,
    "unknown": AgentType.OTHER,
    "static": None,
    "background": None,
    "construction": None,
    "riderless_bicycle": None,
}

#: Sensor-data-set cuboid ``category`` -> AgentType (None = static). Bicycles/motorcycles are annotated both as the

FORECASTING_COLUMNS = ("observed", "track_id", "object_type", "object_category", "timestep", "position_x",
                       "position_y", "heading", "velocity_x", "velocity_y", "scenario_id", "start_timestamp",
                       "end_timestamp", "num_timestamps", "focal_track_id", "city")


class ForecastingSource(Argoverse2Source, format="forecasting"):
    """``format: forecasting``: items are scenario folders."""

    def find_items(self, folder: Path) -> list[Path]:
        return sorted({p.parent for p in folder.glob("*/scenario_*.parquet")} |
                      ({folder} if any(folder.glob("scenario_*.parquet")) else set()))

    def read(self, item: Path, bad: BadPolicy) -> tuple[Recording, list[int]]:
        return self._forecasting(item, bad)

    def _scenario_file(self, item: Path) -> Path:
        files = sorted(item.glob("scenario_*.parquet"))
        if len(files) != 1:
            raise BadFileError(f"{item}: expected one scenario_<id>.parquet, found {[f.name for f in files]}")
        return files[0]

    def _read_scenario(self, path: Path, bad: BadPolicy) -> Any:
        """The official loader; on failure, diagnose with pandas to name the column/row, then apply the policy."""
        api = self._api()
        try:
            return api["load_parquet"](path)
        except Exception as first:  # pyarrow/pandas/av2 raise many types (ArrowInvalid, KeyError, ValueError, ...)
            import pandas as pd

            try:
                frame = pd.read_parquet(path)
            except Exception as e:
                raise CorruptFileError(
                    f"{path}: not a readable parquet file ({type(e).__name__}: {e}); it is truncated or corrupt: "
                    "re-download the scenario"
                ) from e
            missing = [c for c in FORECASTING_COLUMNS if c not in frame.columns]
            if missing:
                raise MissingColumnError(
                    f"{path}: missing column(s) {missing} of the AV2 scenario schema (has {list(frame.columns)})"
                ) from first
            if frame.empty:
                raise EmptyFileError(f"{path}: the scenario has no rows") from first
            drop = set()
            for row, (tid, kind, cat) in enumerate(zip(frame["track_id"], frame["object_type"],
                                                         frame["object_category"])):
                if tid in drop:
                    continue
                if kind not in FORECASTING_TYPES:
                    bad(BadRecordError(
                        f"{path}: row {row} (track {tid}): object_type {kind!r} is not an AV2 object type "
                        f"{sorted(FORECASTING_TYPES)}; set data.source.on_bad_input=skip to drop the track"), "unknown_type")
                    drop.add(tid)
                elif cat not in (0, 1, 2, 3):
                    bad(BadRecordError(f"{path}: row {row} (track {tid}): object_category {cat!r} not in 0..3"),
                        "unknown_category")
                    drop.add(tid)
            if not drop:
                raise BadFileError(f"{path}: the av2 loader failed ({type(first).__name__}: {first})") from first
            frame = frame[~frame["track_id"].isin(drop)].reset_index(drop=True)
            if frame.empty:
                raise BadFileError(f"{path}: no track left after skipping bad ones") from first
            # Same construction as load_argoverse_scenario_parquet, on the cleaned rows.
            return api["ArgoverseScenario"](
                scenario_id=frame["scenario_id"][0],
                timestamps_ns=np.linspace(frame["start_timestamp"][0], frame["end_timestamp"][0],
                                          num=int(frame["num_timestamps"][0])),
                tracks=api["tracks_from_frame"](frame),
                focal_track_id=frame["focal_track_id"][0],
                city_name=frame["city"][0],
                map_id=frame["map_id"][0] if "map_id" in frame.columns else None,
                slice_id=frame["slice_id"][0] if "slice_id" in frame.columns else None,
            )

    def _forecasting(self, item: Path, bad: BadPolicy) -> tuple[Recording, list[int]]:
        path = self._scenario_file(item)
        scenario = self._read_scenario(path, bad)
        api = self._api()
        n = len(scenario.timestamps_ns)
        if n >= 2:
            src_dt = float(np.median(np.diff(np.asarray(scenario.timestamps_ns, np.float64)))) * 1e-9
            if abs(src_dt - SOURCE_DT) > 0.01:
                raise BadFileError(f"{path}: time step {src_dt:.3f} s, expected {SOURCE_DT} s (10 Hz)")
        ids, types, cats, pos, yaw, vel, valid = [], [], [], [], [], [], []
        for track in scenario.tracks:
            tid = str(track.track_id)
            kind = FORECASTING_TYPES[track.object_type.value]
            if kind is None:
                if not self.static_objects:
                    self.stats[f"static_object:{track.object_type.value}"] += 1
                    continue
                kind = AgentType.OTHER
            steps = np.array([s.timestep for s in track.object_states], np.int64)
            if len(steps) == 0:
                continue
            if steps.min() < 0 or steps.max() >= n or len(np.unique(steps)) != len(steps):
                bad(BadRecordError(f"{path}: track {tid}: timesteps {steps.min()}..{steps.max()} outside 0..{n - 1} "
                                   "or repeated"), "bad_timestep")
                continue
            try:  # the av2 loader passes the parquet's values through: text stays text
                where = f"{path}: track {tid}"
                p = numeric_array([s.position for s in track.object_states], f"{where} position_x/y").reshape(-1, 2)
                h = numeric_array([s.heading for s in track.object_states], f"{where} heading")
                v = numeric_array([s.velocity for s in track.object_states], f"{where} velocity_x/y").reshape(-1, 2)
            except BadRecordError as e:
                bad(e)
                continue
            problem = None
            for key, arr, limit in (("position", p, self.max_abs_coordinate), ("heading", h, 1e3),
                                    ("velocity", v, 1e3)):
                problem = coordinate_problem(arr, limit)
                if problem:
                    t_bad = int(steps[first_bad_step(arr, np.ones(len(arr), bool), limit)])
                    bad(BadRecordError(f"{path}: track {tid}, timestep {t_bad}: {key} is {problem}"), problem)
                    break
            if problem:
                continue
            pa, ha, va, ok = np.zeros((n, 2)), np.zeros(n), np.zeros((n, 2)), np.zeros(n, bool)
            pa[steps], ha[steps], va[steps], ok[steps] = p, h, v, True
            ids.append(tid)
            types.append(int(kind))
            cats.append(int(track.category.value))
            pos.append(pa)
            yaw.append(ha)
            vel.append(va)
            valid.append(ok)
        keep = np.arange(self.phase, n, self.k)
        a = len(ids)
        if a == 0:
            raise BadFileError(f"{path}: no usable track")
        lanes = self._lanes(item, scenario.scenario_id)
        rec = Recording(
            source_id=f"av2/{scenario.scenario_id}",
            dt=self.dt,
            positions=np.stack(pos)[:, keep],
            headings=np.stack(yaw)[:, keep],
            velocities=np.stack(vel)[:, keep],
            valid=np.stack(valid)[:, keep],
            sizes=np.zeros((a, 2), np.float32),  # the forecasting data set has no object sizes
            types=np.asarray(types, np.int64),
            agent_ids=ids,
            lanes=lanes,
        )
        focal = str(scenario.focal_track_id)
        scored = int(api["TrackCategory"].SCORED_TRACK.value)
        if self.targets == "focal":
            targets = [i for i, t in enumerate(ids) if t == focal]
        elif self.targets == "scored":
            targets = [i for i, t in enumerate(ids) if t == focal or cats[i] == scored]
        else:
            targets = self._by_type(rec)
        if self.targets in ("focal", "scored") and focal not in ids:
            self.stats["focal_track_dropped"] += 1
        return rec, targets
