"""INTERACTION track files -> one ``Recording``: rows checked (policy ``on_bad_input``), frames on the ``dt`` grid.

Schema (the release's ``vehicle_tracks_XXX.csv``; pedestrian files lack heading and size)::

    track_id, frame_id, timestamp_ms, agent_type, x, y, vx, vy[, psi_rad, length, width]

``frame_id`` indexes time (100 ms apart); rows are never used as time indices.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from retrospect.data.rollout import DiscardCounter
from retrospect.data.scenario import AgentType, LaneMap, Recording
from retrospect.data.sources.bad_input import BadInputPolicy
from retrospect.data.sources.files import natural_key, numeric_column, read_csv_table
from retrospect.data.sources.interaction.errors import BadTrackError, UnknownAgentTypeError
from retrospect.data.sources.interaction.recordings import RecordingFile
from retrospect.data.sources.kinematics import held_headings, whole_multiple
from retrospect.errors import BadTimeAxisError, DataSourceError

log = logging.getLogger(__name__)

VEHICLE_COLUMNS = ("track_id", "frame_id", "timestamp_ms", "agent_type", "x", "y", "vx", "vy", "psi_rad", "length",
                   "width")  # fmt: skip
PEDESTRIAN_COLUMNS = ("track_id", "frame_id", "timestamp_ms", "agent_type", "x", "y", "vx", "vy")

#: INTERACTION ``agent_type`` labels. The data set does not separate pedestrians from cyclists
#: ("pedestrian/bicycle"); both are vulnerable road users, mapped to PEDESTRIAN.
AGENT_TYPES = {
    "car": AgentType.VEHICLE,
    "truck": AgentType.VEHICLE,
    "bus": AgentType.VEHICLE,
    "pedestrian/bicycle": AgentType.PEDESTRIAN,
    "pedestrian": AgentType.PEDESTRIAN,
    "bicycle": AgentType.CYCLIST,
}

#: Pedestrian files carry no size; a nominal footprint (m) so the size feature is not zero.
PEDESTRIAN_SIZE = (0.8, 0.8)
#: Below this speed (m/s) a pedestrian's heading from velocity is noise: keep the previous one.
PEDESTRIAN_MIN_SPEED = 0.2
#: INTERACTION records at 10 Hz: timestamp_ms per frame (a file in seconds or microseconds is off by 1000).
FRAME_PERIOD_MS = 100.0


@dataclass
class _Checks:
    """Per-row reason codes of one file (0 = fine) and the first offending column of each bad row."""

    reason: np.ndarray
    column: np.ndarray
    names: list[str] = field(default_factory=lambda: ["ok"])

    def flag(self, mask: np.ndarray, name: str, column: str) -> None:
        mask = np.asarray(mask, bool) & (self.reason == 0)  # keep the first reason of a row
        if mask.any():
            if name not in self.names:
                self.names.append(name)
            self.reason[mask] = self.names.index(name)
            self.column[mask] = column


class TrackReader:
    """Reads the track files of recordings on a ``dt`` grid, with the source's ``max_abs_coordinate`` and
    bad-input policy."""

    def __init__(self, dt: float, max_abs_coordinate: float, on_bad_input: BadInputPolicy) -> None:
        self.dt, self.max_abs_coordinate, self.on_bad_input = dt, max_abs_coordinate, on_bad_input

    def recording(self, rec: RecordingFile, discards: DiscardCounter) -> Recording:
        """The vehicle (and pedestrian) file of ``rec`` as one Recording, without lanes."""
        tables = [(self.read(rec.vehicles, VEHICLE_COLUMNS, discards), True)]
        if rec.pedestrians is not None:
            tables.append((self.read(rec.pedestrians, PEDESTRIAN_COLUMNS, discards), False))
        return self._to_recording(rec, tables, LaneMap.empty())

    def read(self, path: Path, columns: tuple[str, ...], discards: DiscardCounter) -> pd.DataFrame:
        """Read and check one track file; returns clean rows with a ``type`` code column.

        Bad rows raise ``BadTrackError`` naming file, CSV line and track, or (``on_bad_input=skip``) drop the whole
        track, counted once per track as ``bad_track:<reason>``.
        """
        df = read_csv_table(
            path, columns, "INTERACTION track", dtype={"track_id": str, "agent_type": str},
            hint="re-extract it from the INTERACTION release, or set data.source.on_bad_input=skip to drop the "
            "recording (counted as bad_file:<reason>)",
        )  # fmt: skip
        n = len(df)
        checks = _Checks(np.zeros(n, np.int8), np.full(n, "", object))
        track = df["track_id"]
        checks.flag(
            track.isna().to_numpy() | (track.astype(str).str.strip() == "").to_numpy(),
            "missing_value",
            "track_id",
        )
        numeric = [c for c in columns if c not in ("track_id", "agent_type")]
        values = {}
        for c in numeric:
            values[c] = numeric_column(df, c)
            checks.flag(~np.isfinite(values[c]), "missing_value", c)
        agent = df["agent_type"].str.strip()
        checks.flag(agent.isna().to_numpy(), "missing_value", "agent_type")
        codes = agent.map({k: int(v) for k, v in AGENT_TYPES.items()})
        checks.flag(codes.isna().to_numpy(), "unknown_agent_type", "agent_type")
        frame = values["frame_id"]
        checks.flag(np.isfinite(frame) & (frame != np.round(frame)), "non_integer_frame", "frame_id")
        for c in ("x", "y"):
            checks.flag(np.abs(values[c]) > self.max_abs_coordinate, "absurd_coordinate", c)
        if "length" in values:
            for c in ("length", "width"):
                checks.flag(values[c] <= 0, "invalid_size", c)
        checks.flag(
            df.duplicated(["track_id", "frame_id"], keep="first").to_numpy(), "duplicate_frame", "frame_id"
        )
        ok = checks.reason == 0
        frame_step = self._check_timing(path, frame, values["timestamp_ms"], ok, checks)

        bad = np.flatnonzero(checks.reason)
        if len(bad):
            if self.on_bad_input is BadInputPolicy.error:
                self._raise_row(path, df, bad[0], checks, values)
            # Skip policy: drop every track with a bad row, once per track, under its first bad row's reason.
            tid = track.to_numpy()
            bad_tracks: dict[object, str] = {}
            for i in bad:  # only the bad rows are visited (few); the clean rows stay vectorised
                key = tid[i]
                if isinstance(key, float) or key is None or (isinstance(key, str) and not key.strip()):
                    discards["bad_row:missing_track_id"] += 1
                    continue
                bad_tracks.setdefault(key, checks.names[checks.reason[i]])
            for reason in bad_tracks.values():
                discards[f"bad_track:{reason}"] += 1
            keep = ~track.isin(list(bad_tracks)).to_numpy() & (checks.reason == 0)
            log.warning("%s: dropped %d track(s) with bad rows (on_bad_input=skip)", path, len(bad_tracks))
        else:
            keep = np.ones(n, bool)
        out = pd.DataFrame({c: values[c][keep] for c in numeric})
        out.insert(0, "track_id", track.to_numpy()[keep].astype(str))
        out["type"] = codes.to_numpy()[keep].astype(np.int8)
        out["line"] = np.flatnonzero(keep) + 2
        out.attrs["frame_step"] = frame_step  # frames per dt, checked against the file's frame period
        return out

    def _check_timing(
        self, path: Path, frame: np.ndarray, ts: np.ndarray, ok: np.ndarray, checks: _Checks
    ) -> int:
        """Frame ids index time: check that timestamps follow one frame period that divides ``dt``.

        Returns the number of frames per ``dt`` (1 at 10 Hz with dt 0.1; 2 subsamples to 5 Hz).
        """
        f, t = frame[ok], ts[ok]
        if len(np.unique(f)) < 2:
            return 1  # a single frame: nothing to check, nothing to subsample
        order = np.argsort(f, kind="stable")
        f, t = f[order], t[order]
        step = np.diff(f) > 0
        period = float(np.median(np.diff(t)[step] / np.diff(f)[step]))  # ms per frame (100 in INTERACTION)
        if not period > 0:
            raise BadTimeAxisError(
                f"{path}: timestamp_ms does not increase with frame_id; cannot derive the frame period"
            )
        if not FRAME_PERIOD_MS / 20 <= period <= FRAME_PERIOD_MS * 20:
            raise BadTimeAxisError(
                f"{path}: timestamp_ms advances {period:g} per frame; INTERACTION frames are {FRAME_PERIOD_MS:g} ms "
                "apart, so the column is not in milliseconds: convert it, or set data.source.on_bad_input=skip"
            )
        offset = float(np.median(t - f * period))
        checks.flag(np.abs(ts - (frame * period + offset)) > 1.0, "timestamp_mismatch", "timestamp_ms")
        k = whole_multiple(self.dt * 1000.0, period)
        if k is None:
            raise DataSourceError(
                f"{path}: frames are {period:g} ms apart, so data.source.dt={self.dt} s is not a whole number of "
                f"frames; use a multiple of {period / 1000:g} s"
            )
        return k

    def _raise_row(self, path: Path, df: pd.DataFrame, row: int, checks: _Checks, values: dict) -> None:
        reason, column = checks.names[checks.reason[row]], checks.column[row]
        shown = ", ".join(f"{c}={df[c].iloc[row]!r}" for c in column.split(",") if c in df.columns)
        what = {
            "missing_value": "a missing or non-numeric value",
            "unknown_agent_type": f"an unknown agent_type (known: {sorted(AGENT_TYPES)})",
            "non_integer_frame": "a non-integer frame_id",
            "absurd_coordinate": f"a coordinate beyond +-{self.max_abs_coordinate:g} m",
            "invalid_size": "a non-positive length or width",
            "duplicate_frame": "a second row for the same track and frame",
            "timestamp_mismatch": "a timestamp_ms that does not match its frame_id",
        }[reason]
        cls = UnknownAgentTypeError if reason == "unknown_agent_type" else BadTrackError
        raise cls(
            f"{path}: line {row + 2} (track_id {df['track_id'].iloc[row]!r}): {what} in column '{column}' ({shown}); "
            "fix or remove the track, or set data.source.on_bad_input=skip to drop such tracks (counted by reason)"
        )

    # ---------------------------------------------------------------------------------------- arrays
    def _to_recording(
        self, rec: RecordingFile, tables: list[tuple[pd.DataFrame, bool]], lanes: LaneMap
    ) -> Recording:
        """Vehicle (and pedestrian) rows -> one Recording over the recording's frame range, subsampled by dt."""
        steps = {t.attrs["frame_step"] for t, _ in tables if len(t) > 1}
        if len(steps) > 1:
            raise DataSourceError(
                f"recording {rec.name}: its vehicle and pedestrian files have different frame periods"
            )
        k = steps.pop() if steps else 1
        frames = [t["frame_id"].to_numpy() for t, _ in tables if len(t)]
        f0 = int(min(f.min() for f in frames)) if frames else 0
        f1 = int(max(f.max() for f in frames)) if frames else 0
        num_steps = (f1 - f0) // k + 1
        parts = []
        for table, is_vehicle in tables:
            on_grid = ((table["frame_id"].to_numpy().astype(np.int64) - f0) % k) == 0
            parts.append(self._agent_arrays(table[on_grid], is_vehicle, f0, k, num_steps))
        cat = {key: np.concatenate([p[key] for p in parts]) for key in parts[0] if key != "ids"}
        if not parts:
            raise DataSourceError(f"recording {rec.name}: no track file")
        return Recording(
            source_id=f"interaction/{rec.name}",
            dt=self.dt,
            positions=cat["positions"],
            headings=cat["headings"],
            velocities=cat["velocities"],
            valid=cat["valid"],
            sizes=cat["sizes"],
            types=cat["types"],
            agent_ids=[i for p in parts for i in p["ids"]],
            lanes=lanes,
        )

    @staticmethod
    def _agent_arrays(table: pd.DataFrame, is_vehicle: bool, f0: int, k: int, num_steps: int) -> dict:
        ids = sorted(table["track_id"].unique(), key=natural_key)
        a_idx = pd.Categorical(table["track_id"], categories=ids).codes.astype(np.int64)
        t_idx = (table["frame_id"].to_numpy().astype(np.int64) - f0) // k
        n = len(ids)
        pos = np.zeros((n, num_steps, 2), np.float32)
        vel = np.zeros((n, num_steps, 2), np.float32)
        yaw = np.zeros((n, num_steps), np.float32)
        valid = np.zeros((n, num_steps), bool)
        pos[a_idx, t_idx] = table[["x", "y"]].to_numpy()
        vel[a_idx, t_idx] = table[["vx", "vy"]].to_numpy()
        valid[a_idx, t_idx] = True
        first = table.groupby("track_id", sort=False).first().reindex(ids)
        if is_vehicle:
            yaw[a_idx, t_idx] = np.arctan2(
                np.sin(table["psi_rad"]), np.cos(table["psi_rad"])
            )  # wrap to (-pi, pi]
            sizes = first[["length", "width"]].to_numpy(np.float32)
        else:
            # No heading column: direction of the velocity; below walking noise keep the previous heading.
            moving = valid & (np.linalg.norm(vel, axis=-1) >= PEDESTRIAN_MIN_SPEED)
            yaw = held_headings(vel, moving, valid).astype(np.float32)
            sizes = np.tile(np.asarray(PEDESTRIAN_SIZE, np.float32), (n, 1))
        return {
            "positions": pos, "velocities": vel, "headings": yaw, "valid": valid, "sizes": sizes,
            "types": first["type"].to_numpy(np.int8), "ids": [str(i) for i in ids],
        }  # fmt: skip
