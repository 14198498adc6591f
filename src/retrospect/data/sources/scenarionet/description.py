"""One ScenarioNet "ScenarioDescription" (a pickled dict, see the package docstring) read into arrays: its time
grid, each track (types, states, causal velocities where asked) and its lanes, every bad value a named error
naming file and key, or dropped and counted under the bad-input policy."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from retrospect.data.scenario import AgentType, LaneMap
from retrospect.data.sources.bad_input import BadPolicy
from retrospect.data.sources.files import boolean_mask, numeric_array
from retrospect.data.sources.kinematics import causal_velocity, coordinate_problem, first_bad_step
from retrospect.data.sources.lane_maps import lane_turn_direction, lanes_from_lists
from retrospect.errors import BadFileError, BadRecordError

#: ScenarioNet (MetaDriveType) object types -> AgentType; ``None`` = static object (not an agent unless asked).
SCENARIONET_TYPES: dict[str, AgentType | None] = {
    "VEHICLE": AgentType.VEHICLE,
    "PEDESTRIAN": AgentType.PEDESTRIAN,
    "CYCLIST": AgentType.CYCLIST,
    "OTHER": AgentType.OTHER,
    "UNSET": AgentType.OTHER,
    "TRAFFIC_CONE": None,
    "TRAFFIC_BARRIER": None,
    "TRAFFIC_OBJECT": None,
    "TRAFFIC_LIGHT": None,
    "GROUND_PLANE": None,
    "BUILDING": None,
}


@dataclass
class DescriptionReader:
    """Reads the parts of a ScenarioDescription with the source's settings; ``stats`` is the source's counter."""

    static_objects: bool
    velocity: str
    lane_types: list[str]
    max_abs_coordinate: float
    stats: Counter

    @staticmethod
    def timing(path: Path, data: dict) -> tuple[float, int]:
        """(source step in s, number of source steps), from ``metadata.ts`` / ``timestep`` or ``sample_rate``."""
        meta = data["metadata"]
        lengths = set()
        for t in data["tracks"].values():
            if isinstance(t, dict) and isinstance(t.get("state"), dict) and "valid" in t["state"]:
                lengths.add(np.asarray(t["state"]["valid"]).reshape(-1).shape[0])
        length = data.get("length", meta.get("track_length", max(lengths) if lengths else 0))
        n = numeric_array(length, f"{path}: length")
        if n.size != 1 or n.item() != round(n.item()) or n.item() < 0:
            raise BadFileError(f"{path}: length = {length!r} is not a number of steps", "bad_length")
        ts = meta.get("ts", meta.get("timestep"))
        if ts is not None and np.asarray(ts).size >= 2:
            ts = numeric_array(ts, f"{path}: metadata.ts").reshape(-1)
            d = np.diff(ts)
            src_dt = float(np.median(d))
            if not np.isfinite(d).all() or src_dt <= 0 or np.abs(d - src_dt).max() > 0.1 * src_dt:
                raise BadFileError(
                    f"{path}: metadata.ts is not a regular, increasing time grid (steps {d.min():.3f}..{d.max():.3f} s)",
                    "bad_time_axis",
                )
        elif "sample_rate" in meta:
            # ScenarioNet stores the step in seconds (0.1 = 10 Hz)
            src_dt = float(numeric_array(meta["sample_rate"], f"{path}: metadata.sample_rate").reshape(-1)[0])
        else:
            raise BadFileError(f"{path}: metadata has neither 'ts'/'timestep' nor 'sample_rate'; cannot tell the rate")
        if not 0.01 <= src_dt <= 10.0:  # ScenarioNet conversions are 2-10 Hz; anything else is in another unit
            raise BadFileError(
                f"{path}: the source step is {src_dt:g} s, not a time step in seconds (ScenarioNet stores seconds)",
                "bad_time_axis",
            )
        return src_dt, int(n.item())

    def track(self, path: Path, tid: str, track: Any, n: int, src_dt: float, bad: BadPolicy):
        """-> (AgentType, pos (n,2), yaw (n,), vel (n,2), valid (n,), size (2,)) or None (static / skipped)."""
        where = f"{path}: tracks[{tid!r}]"
        if not isinstance(track, dict) or "type" not in track or not isinstance(track.get("state"), dict):
            bad(BadRecordError(f"{where}: expected a dict with 'type' and 'state'"), "malformed_track")
            return None
        kind = str(track["type"])
        if kind not in SCENARIONET_TYPES:
            bad(
                BadRecordError(
                    f"{where}.type = {kind!r} is not a known ScenarioNet object type {sorted(SCENARIONET_TYPES)}; "
                    "map it in SCENARIONET_TYPES or set data.source.on_bad_input=skip"
                ),
                "unknown_type",
            )
            return None
        a_type = SCENARIONET_TYPES[kind]
        if a_type is None:
            if not self.static_objects:
                self.stats[f"static_object:{kind}"] += 1
                return None
            a_type = AgentType.OTHER
        state = track["state"]
        for key in ("position", "valid", "heading"):
            if key not in state:
                bad(BadRecordError(f"{where}.state has no {key!r} (keys {sorted(state)})"), "missing_key")
                return None
        try:
            p = numeric_array(state["position"], f"{where}.state.position")
            ok = boolean_mask(state["valid"], f"{where}.state.valid").reshape(-1)
            h = numeric_array(state["heading"], f"{where}.state.heading").reshape(-1)
            given = "velocity" in state and self.velocity == "given"
            v = numeric_array(state["velocity"], f"{where}.state.velocity") if given else None
            sizes = {key: numeric_array(state[key], f"{where}.state.{key}").reshape(-1)
                     for key in ("length", "width") if key in state}  # fmt: skip
        except BadRecordError as e:
            bad(e)
            return None
        if p.ndim != 2 or p.shape[0] != n or p.shape[1] < 2 or ok.shape[0] != n or h.shape[0] != n:
            bad(
                BadRecordError(
                    f"{where}.state shapes position {p.shape}, valid {ok.shape}, heading {h.shape} do not match the "
                    f"scenario length {n}"
                ),
                "bad_shape",
            )
            return None
        p = p[:, :2]
        if v is None:
            v = causal_velocity(p[None], ok[None], np.arange(n, dtype=np.float64) * src_dt)[0][0]
        elif v.shape[0] != n or v.ndim != 2 or v.shape[1] < 2:
            bad(BadRecordError(f"{where}.state.velocity has shape {v.shape}, expected ({n}, 2)"), "bad_shape")
            return None
        v = v[:, :2]
        for key, arr in (("position", p), ("heading", h), ("velocity", v)):
            limit = self.max_abs_coordinate if key == "position" else 1e4  # |heading| or |v| beyond 1e4 is corrupt
            problem = coordinate_problem(arr[ok], limit)
            if problem:
                step = first_bad_step(arr, ok, limit)
                bad(BadRecordError(f"{where}.state.{key} is {problem} at step {step}"), problem)
                return None
        size = np.zeros(2, np.float32)
        for j, key in enumerate(("length", "width")):
            if key in sizes:
                arr = sizes[key]
                vals = arr[ok] if arr.shape[0] == n else arr
                vals = vals[np.isfinite(vals)]
                size[j] = float(np.median(vals)) if vals.size else 0.0
        return a_type, p, h, v, ok, size

    def lanes(self, path: Path, features: Any, bad: BadPolicy) -> LaneMap:
        if not isinstance(features, dict):
            raise BadFileError(f"{path}: map_features must be a dict, got {type(features).__name__}")
        lines, attrs, ids = [], [], []
        wanted = set(self.lane_types)
        for fid, feat in features.items():
            if not isinstance(feat, dict) or feat.get("type") not in wanted:
                continue
            where = f"{path}: map_features[{fid!r}]"
            if "polyline" not in feat:
                bad(BadRecordError(f"{where} (type {feat['type']}) has no 'polyline'"), "lane_without_polyline")
                continue
            try:
                line = numeric_array(feat["polyline"], f"{where}.polyline")
                speeds = {key: numeric_array(feat[key], f"{where}.{key}").reshape(-1)
                          for key in ("speed_limit_kmh", "speed_limit_mph") if feat.get(key) is not None}  # fmt: skip
            except BadRecordError as e:
                bad(e, "lane_not_numeric")
                continue
            if line.ndim != 2 or line.shape[1] < 2:
                bad(BadRecordError(f"{where}.polyline has shape {line.shape}, expected (N, 2|3)"), "lane_bad_shape")
                continue
            line = line[:, :2]
            problem = coordinate_problem(line, self.max_abs_coordinate)
            if problem:
                bad(BadRecordError(f"{where}.polyline is {problem}"), f"lane_{problem}")
                continue
            if len(line) < 2:
                self.stats["lane_with_one_point"] += 1
                continue
            speed = 0.0
            if speeds.get("speed_limit_kmh", np.zeros(0)).size:
                speed = float(speeds["speed_limit_kmh"][0]) / 3.6
            elif speeds.get("speed_limit_mph", np.zeros(0)).size:
                speed = float(speeds["speed_limit_mph"][0]) * 0.44704
            # ScenarioNet keeps no intersection flag; Waymo/nuScenes conversions lose it -> 0.
            lines.append(line)
            attrs.append([0.0, speed if np.isfinite(speed) else 0.0, float(lane_turn_direction(line))])
            ids.append(str(fid))
        return lanes_from_lists(lines, attrs, ids)
