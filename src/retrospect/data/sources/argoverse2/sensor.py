"""Argoverse 2 sensor data set logs: ``annotations.feather`` (or ``annotations_with_ego.feather``) with 3D cuboids in
the ego frame of each sweep, composed with ``city_SE3_egovehicle.feather`` at the same timestamp into city
coordinates, and the vector map ``map/log_map_archive_*.json``. Logs are continuous (~15.5 s at 10 Hz): rollouts are
cut for every vehicle (or agent) tracked long enough, windows every ``hop`` steps. Velocities are causal backward
differences over the sweep timestamps (``kinematics.causal_velocity``). The ego is added from the pose table when
the annotations hold no ``EGO_VEHICLE`` track (``include_ego``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from retrospect.data.scenario import AgentType, Recording
from retrospect.data.sources.argoverse2.source import SOURCE_DT, Argoverse2Source
from retrospect.data.sources.bad_input import BadPolicy
from retrospect.data.sources.kinematics import VELOCITY_METHOD, causal_velocity, coordinate_problem
from retrospect.errors import BadFileError, BadRecordError, CorruptFileError, EmptyFileError, MissingColumnError

#: device and as the rider; both count as CYCLIST (a parked one simply does not move).
SENSOR_TYPES: dict[str, AgentType | None] = {
    **{c: AgentType.VEHICLE for c in (
        "REGULAR_VEHICLE", "LARGE_VEHICLE", "BUS", "BOX_TRUCK", "TRUCK", "TRUCK_CAB", "VEHICULAR_TRAILER",
        "SCHOOL_BUS", "ARTICULATED_BUS", "RAILED_VEHICLE", "EGO_VEHICLE")},
    **{c: AgentType.PEDESTRIAN for c in ("PEDESTRIAN", "STROLLER", "WHEELCHAIR", "OFFICIAL_SIGNALER")},
    **{c: AgentType.CYCLIST for c in (
        "BICYCLIST", "MOTORCYCLIST", "WHEELED_RIDER", "BICYCLE", "MOTORCYCLE", "WHEELED_DEVICE")},
    **{c: AgentType.OTHER for c in ("DOG", "ANIMAL")},
    **{c: None for c in (
        "BOLLARD", "CONSTRUCTION_CONE", "CONSTRUCTION_BARREL", "SIGN", "STOP_SIGN", "MOBILE_PEDESTRIAN_CROSSING_SIGN",
        "MOBILE_PEDESTRIAN_SIGN", "TRAFFIC_LIGHT_TRAILER", "MESSAGE_BOARD_TRAILER")},
}


SENSOR_COLUMNS = ("timestamp_ns", "track_uuid", "category", "length_m", "width_m", "qw", "qx", "qy", "qz", "tx_m",
                  "ty_m", "tz_m")
TEXT_COLUMNS = ("track_uuid", "category")  # the sensor tables' only non-numeric columns
POSE_COLUMNS = ("timestamp_ns", "qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m")


class SensorLogSource(Argoverse2Source, format="sensor"):
    """``format: sensor``: items are log folders."""

    def find_items(self, folder: Path) -> list[Path]:
        found = sorted(p.parent for p in folder.glob("*/city_SE3_egovehicle.feather"))
        if (folder / "city_SE3_egovehicle.feather").is_file():
            found.append(folder)
        return found

    def read(self, item: Path, bad: BadPolicy) -> tuple[Recording, list[int]]:
        return self._sensor(item, bad)

    def format_settings(self) -> dict:
        # sensor logs derive velocities (forecasting scenarios carry their own): rebuild caches of the earlier
        # central differences
        return {"velocity": VELOCITY_METHOD}

    def _sensor(self, item: Path, bad: BadPolicy) -> tuple[Recording, list[int]]:
        api = self._api()
        candidates = [item / "annotations_with_ego.feather", item / "annotations.feather"]
        ann_path = next((p for p in candidates if p.is_file()), None)
        if ann_path is None:
            raise BadFileError(f"{item}: no annotations.feather or annotations_with_ego.feather")
        ann = self._read_feather(ann_path, SENSOR_COLUMNS)
        pose_path = item / "city_SE3_egovehicle.feather"
        poses = self._read_feather(pose_path, POSE_COLUMNS)
        pose_ts = poses["timestamp_ns"].to_numpy(np.int64)
        order = np.argsort(pose_ts)
        pose_ts = pose_ts[order]
        pose_r = api["quat_to_mat"](poses[["qw", "qx", "qy", "qz"]].to_numpy(np.float64)[order])  # (P, 3, 3)
        pose_t = poses[["tx_m", "ty_m", "tz_m"]].to_numpy(np.float64)[order]
        if coordinate_problem(pose_t, self.max_abs_coordinate) or not np.isfinite(pose_r).all():
            raise BadFileError(f"{pose_path}: ego poses contain NaN or absurd values")

        grid = np.unique(ann["timestamp_ns"].to_numpy(np.int64))
        if len(grid) >= 2:
            steps = np.diff(grid) * 1e-9
            if (np.abs(steps - SOURCE_DT) > 0.5 * SOURCE_DT).any():
                worst = int(np.argmax(np.abs(steps - SOURCE_DT)))
                raise BadFileError(
                    f"{ann_path}: sweeps are not at 10 Hz (gap of {steps[worst]:.3f} s after timestamp "
                    f"{grid[worst]}); the log is incomplete"
                )
        col_of = {int(t): i for i, t in enumerate(grid)}
        at = np.searchsorted(pose_ts, grid)
        no_pose = (at >= len(pose_ts)) | (pose_ts[np.minimum(at, len(pose_ts) - 1)] != grid)
        if no_pose.any():
            raise BadFileError(
                f"{pose_path}: no ego pose at annotation timestamp {grid[np.argmax(no_pose)]}; every annotation "
                "timestamp must be in the pose table"
            )
        grid_r, grid_t = pose_r[at], pose_t[at]  # (T, 3, 3), (T, 3)

        cats = ann["category"].astype(str).to_numpy()
        tracks = ann["track_uuid"].astype(str).to_numpy()
        ts = ann["timestamp_ns"].to_numpy(np.int64)
        q = ann[["qw", "qx", "qy", "qz"]].to_numpy(np.float64)
        t_obj = ann[["tx_m", "ty_m", "tz_m"]].to_numpy(np.float64)
        lw = ann[["length_m", "width_m"]].to_numpy(np.float64)
        drop: set[str] = set()
        for row in np.flatnonzero(~np.isin(cats, list(SENSOR_TYPES))):
            if tracks[row] not in drop:
                bad(BadRecordError(
                    f"{ann_path}: row {row} (track {tracks[row]}): category {cats[row]!r} is not an AV2 sensor "
                    "category; map it in SENSOR_TYPES or set data.source.on_bad_input=skip"), "unknown_type")
                drop.add(tracks[row])
        finite = np.isfinite(q).all(1) & np.isfinite(t_obj).all(1) & np.isfinite(lw).all(1)
        absurd = np.abs(np.nan_to_num(t_obj)).max(1) > self.max_abs_coordinate
        for row in np.flatnonzero(~finite | absurd):
            if tracks[row] not in drop:
                what = "non_finite" if not finite[row] else "absurd_coordinate"
                bad(BadRecordError(f"{ann_path}: row {row} (track {tracks[row]}, timestamp {ts[row]}): pose or size "
                                   f"is {what}"), what)
                drop.add(tracks[row])

        cols = np.array([col_of[int(t)] for t in ts], np.int64)
        rot = np.einsum("nab,nbc->nac", grid_r[cols], api["quat_to_mat"](q))
        xy = (np.einsum("nab,nb->na", grid_r[cols], t_obj) + grid_t[cols])[:, :2]
        heading = np.arctan2(rot[:, 1, 0], rot[:, 0, 0])

        names = [t for t in dict.fromkeys(tracks.tolist()) if t not in drop]
        kinds = {}
        for t, c in zip(tracks, cats):
            kinds.setdefault(t, c)
        agent_rows, agent_types = [], []
        for t in names:
            kind = SENSOR_TYPES[kinds[t]]
            if kind is None:
                if not self.static_objects:
                    self.stats[f"static_object:{kinds[t]}"] += 1
                    continue
                kind = AgentType.OTHER
            agent_rows.append(t)
            agent_types.append(int(kind))
        index = {t: i for i, t in enumerate(agent_rows)}
        a, n = len(agent_rows), len(grid)
        pos, yaw, valid = np.zeros((a, n, 2)), np.zeros((a, n)), np.zeros((a, n), bool)
        sizes = np.zeros((a, 2), np.float32)
        for row in range(len(tracks)):
            i = index.get(tracks[row])
            if i is None:
                continue
            c = cols[row]
            if valid[i, c]:
                bad(BadRecordError(f"{ann_path}: row {row}: track {tracks[row]} annotated twice at {ts[row]}"),
                    "duplicate_timestamp")
                continue
            pos[i, c], yaw[i, c], valid[i, c] = xy[row], heading[row], True
            sizes[i] = lw[row]
        if self.include_ego and "EGO_VEHICLE" not in set(kinds.values()):
            agent_rows.append("ego")
            agent_types.append(int(AgentType.VEHICLE))
            pos = np.concatenate([pos, grid_t[None, :, :2]])
            yaw = np.concatenate([yaw, np.arctan2(grid_r[:, 1, 0], grid_r[:, 0, 0])[None]])
            valid = np.concatenate([valid, np.ones((1, n), bool)])
            sizes = np.concatenate([sizes, np.asarray([self.ego_size], np.float32)])
        times = (grid - grid[0]) * 1e-9
        vel, _ = causal_velocity(pos, valid, times)  # on the 10 Hz sweeps, before keeping every k-th
        keep = np.arange(self.phase, n, self.k)
        rec = Recording(
            source_id=f"av2_sensor/{item.name}",
            dt=self.dt,
            positions=pos[:, keep],
            headings=yaw[:, keep],
            velocities=vel[:, keep],
            valid=valid[:, keep],
            sizes=sizes,
            types=np.asarray(agent_types, np.int64),
            agent_ids=agent_rows,
            lanes=self._lanes(item / "map", None),
        )
        return rec, self._by_type(rec)

    def _read_feather(self, path: Path, columns: tuple[str, ...]) -> Any:
        if not path.is_file():
            raise BadFileError(f"{path}: file not found")
        try:
            frame = self._api()["read_feather"](path)
        except Exception as e:  # pyarrow raises ArrowInvalid/OSError on truncated files
            raise CorruptFileError(
                f"{path}: not a readable feather file ({type(e).__name__}: {e}); it is truncated or corrupt"
            ) from e
        missing = [c for c in columns if c not in frame.columns]
        if missing:
            raise MissingColumnError(f"{path}: missing column(s) {missing} (has {list(frame.columns)})")
        import pandas as pd

        for c in columns:
            if c not in TEXT_COLUMNS and not pd.api.types.is_numeric_dtype(frame[c]):
                raise BadRecordError(
                    f"{path}: column {c!r} holds {frame[c].dtype} values such as {frame[c].iloc[0]!r}, not numbers; "
                    "the file is damaged", "not_numeric",
                )
        if frame.empty:
            raise EmptyFileError(f"{path}: the table has no rows")
        return frame
