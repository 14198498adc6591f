"""Argoverse 1.1 motion forecasting CSVs -> rollout samples of the AGENT (optionally with the HD vector map).

Each sequence is one ``<id>.csv`` with ``TIMESTAMP, TRACK_ID, OBJECT_TYPE, X, Y, CITY_NAME``: 50 frames, nominally
10 Hz (2 s observed + 3 s future). Timestamps are irregular in real files (jitter, and some sequences recorded at
3-5 Hz), so every track is resampled onto a regular ``dt`` grid anchored at the sequence's first timestamp
(linear interpolation inside the track's span, no extrapolation) and rows are never used as time indices. The
files have no heading or velocity: both are derived causally on the grid (heading from the displacement over the last
``heading_lag`` steps, velocity = backward difference, 0 at a track's first point).

The paper's closed-loop preprocessing keeps 1.6 s of history (16 points incl. the current one: ``history=15``) and
30 future steps, which leaves R=5 rollout steps 0.1 s apart in the 50 frames; the open-loop baseline uses the full
2 s (``history=19``, R=1). The last rollout step's current time is then the benchmark's observation end (t0+1.9 s).

Layout: the official ``<root>/{train,val}/data/*.csv`` (``split_dirs``), or one folder of CSVs split by a seeded
``val_fraction`` (the 300-sequence sample). HD maps (``map_dir``) are optional; without them lanes are empty.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import MISSING

from retrospect.data.plausibility import time_axis_problem
from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec, build_rollout
from retrospect.data.scenario import AgentType, LaneMap, Recording, Scenario
from retrospect.data.sources.argoverse1_map import CityLaneMap, city_map_path, load_vector_map
from retrospect.data.sources.base import RecordingSource, SourceConfig
from retrospect.data.sources.files import (
    existing_folder,
    file_signature,
    files_digest,
    natural_key,
    numeric_column,
    read_csv_table,
)
from retrospect.data.sources.kinematics import VELOCITY_METHOD, causal_velocity, motion_headings
from retrospect.data.sources.splits import holdout_indices
from retrospect.errors import BadRecordError, BadTimeAxisError, DataSourceError, NoScenariosError

log = logging.getLogger(__name__)

COLUMNS = ("TIMESTAMP", "TRACK_ID", "OBJECT_TYPE", "X", "Y", "CITY_NAME")
OBJECT_TYPES = ("AGENT", "AV", "OTHERS")
#: AV1 gives no object class or size; its forecasting tracks are predominantly vehicles.
DEFAULT_SIZE = (4.5, 2.0)


# A sequence CSV that cannot be parsed raises the shared CorruptFileError, one that lacks a column of the official
# schema MissingColumnError, one without rows EmptyFileError, one whose timestamps go back or are not seconds
# BadTimeAxisError (all from retrospect.errors); like BadSequenceError they carry a ``reason`` for the skip count.
class Argoverse1DataError(DataSourceError):
    """Bad Argoverse 1 input."""


class BadSequenceError(Argoverse1DataError, BadRecordError):
    """A row or the structure of a sequence is invalid (NaN, absurd coordinate, AGENT count, city)."""


@dataclass
class Argoverse1SourceConfig(SourceConfig):
    """Schema of ``data.source`` for Argoverse 1 (checked by Hydra at composition)."""

    _target_: str = "retrospect.data.sources.argoverse1.Argoverse1Source"
    root: str = MISSING
    # e.g. {train: train/data, val: val/data} (the official layout); null: val_fraction of the CSVs under root.
    # Typed Any (checked by the constructor): OmegaConf cannot merge an override into a None-valued (or, in struct
    # mode, an empty) Dict[str, str] node, so `data.source.split_dirs={train: ..., val: ...}` would fail.
    split_dirs: Any = None
    val_fraction: float = 0.2
    split_seed: int = 0
    limit_files: int | None = None  # per split, the first N sequences (quick runs, tests)
    map_dir: str | None = (
        None  # folder with pruned_argoverse_{MIA_10316,PIT_10314}_vector_map.xml; None: no lanes
    )
    dt: float = 0.1  # the resampling grid (s)
    max_gap: float = 0.3  # s; a larger gap between timestamps inside the needed span rejects the sequence
    edge_tolerance: float = 0.05  # s; a grid point this close outside a track's span takes the end value
    grid_tolerance: float = 0.01  # s; sequences with a timestamp further off the grid count as "resampled"
    heading_lag: int = 5  # grid steps of displacement that define the heading (LAformer: last 6 points)
    heading_min_displacement: float = 0.5  # m over heading_lag; slower agents keep their previous heading
    map_margin: float = 10.0  # m added to spec.lane_radius around the AGENT's path when cropping the city map


CONFIG = Argoverse1SourceConfig


@dataclass(frozen=True)
class _Sequence:
    """One checked sequence. Track k (AGENT first, AV, OTHERS by id) is rows starts[k]:starts[k+1], by time."""

    ids: list[str]
    starts: np.ndarray
    t: np.ndarray
    xy: np.ndarray
    city: str


class Argoverse1Source(RecordingSource):
    """Argoverse 1 forecasting sequences as rollouts of their AGENT; see the module docstring."""

    name = "Argoverse 1"
    Config = Argoverse1SourceConfig

    def __init__(self, config: Argoverse1SourceConfig | None = None, /, **options: Any) -> None:
        """From an ``Argoverse1SourceConfig`` or, as Hydra instantiates ``data.source``, from its fields."""
        cfg = self.configure(config, options)
        self.root = existing_folder(
            cfg.root, lambda folder: DataSourceError(f"Argoverse 1 root {folder} is not a folder; set data.source.root")
        )
        if not cfg.dt > 0 or not cfg.max_gap > 0 or cfg.heading_lag < 1:
            raise DataSourceError(
                f"need dt > 0, max_gap > 0, heading_lag >= 1 (got {cfg.dt}, {cfg.max_gap}, {cfg.heading_lag})"
            )
        if not 0.0 <= cfg.val_fraction <= 1.0:
            raise DataSourceError(f"data.source.val_fraction must lie in [0, 1], got {cfg.val_fraction}")
        split_dirs = cfg.split_dirs
        if split_dirs is not None and (
            not isinstance(split_dirs, Mapping) or not all(isinstance(v, str) for v in split_dirs.values())
        ):
            raise DataSourceError(
                f"data.source.split_dirs={split_dirs!r} must map split names to folders under root, e.g. "
                "'data.source.split_dirs={train: train/data, val: val/data}', or be null (one folder, val_fraction)"
            )
        self.split_dirs = {str(k): v for k, v in split_dirs.items()} if split_dirs else None
        self.val_fraction = float(cfg.val_fraction)
        self.split_seed = int(cfg.split_seed)
        self.limit_files = cfg.limit_files
        self.map_dir = Path(cfg.map_dir).expanduser().resolve() if cfg.map_dir else None
        self.dt = float(cfg.dt)
        self.max_gap = float(cfg.max_gap)
        self.edge_tolerance = float(cfg.edge_tolerance)
        self.grid_tolerance = float(cfg.grid_tolerance)
        self.heading_lag = int(cfg.heading_lag)
        self.heading_min_displacement = float(cfg.heading_min_displacement)
        self.map_margin = float(cfg.map_margin)
        self._maps: dict[str, CityLaneMap] = {}
        self._split_files = self._assign_splits()
        self._split_of = {path: split for split, files in self._split_files.items() for path in files}
        self.splits: tuple[str, ...] = tuple(self._split_files)

    # ---------------------------------------------------------------------------------------- splits
    @staticmethod
    def _csvs(folder: Path) -> list[Path]:
        # Natural order (2.csv before 10.csv) so "the first N" reads as expected.
        return sorted(folder.glob("*.csv"), key=lambda p: natural_key(p.stem))

    def _assign_splits(self) -> dict[str, list[Path]]:
        if self.split_dirs is not None:
            out = {}
            for split, rel in self.split_dirs.items():
                folder = (self.root / rel).resolve()
                if not folder.is_dir():
                    raise DataSourceError(
                        f"split {split!r}: folder {folder} does not exist (data.source.split_dirs.{split}={rel!r} "
                        f"under root {self.root})"
                    )
                out[split] = self._csvs(folder)
        else:
            files = self._csvs(self.root)
            if not files:
                nested = sorted({p.parent for p in self.root.glob("*/*.csv")})
                if len(nested) == 1:  # the sample's layout: <root>/data/*.csv
                    files = self._csvs(nested[0])
            val = holdout_indices(len(files), self.val_fraction, self.split_seed)
            out = {
                "train": [f for i, f in enumerate(files) if i not in val],
                "val": [f for i, f in enumerate(files) if i in val],
            }
        if not any(out.values()):
            raise NoScenariosError(
                f"no Argoverse 1 sequence CSVs under {self.root} (split_dirs={self.split_dirs})"
            )
        if self.limit_files is not None:
            out = {k: v[: self.limit_files] for k, v in out.items()}
        for split, files in out.items():
            log.info("Argoverse 1 %s: %d sequences", split, len(files))
        return out

    def split_files(self, split: str) -> list[Path]:
        self.check_split(split)
        return list(self._split_files[split])

    # ---------------------------------------------------------------------------------------- the contract
    def items(self, split: str) -> list[Path]:
        return self._split_files[split]

    def cut(self, item: Path, recording: Recording, targets: list[int], spec: RolloutSpec,
            discards: DiscardCounter) -> Iterator[RolloutSample]:  # fmt: skip
        """One rollout per sequence: the AGENT's, from the first grid point. ``stats`` counts (per split, reset by
        ``rollouts``): sequences, loaded, resampled, irregular, rejected:<reason>, rollouts."""
        self.stats["loaded"] += 1
        sample = build_rollout(Scenario(**recording.__dict__, target=targets[0]), spec, start=0)
        if isinstance(sample, str):
            discards[sample] += 1
            self.stats[f"rejected:{sample}"] += 1
            return
        self.stats["rollouts"] += 1
        yield sample

    def load_scenario(self, path: Path, spec: RolloutSpec, discards: DiscardCounter | None = None) -> Scenario | None:
        """The checked sequence as a Scenario of its AGENT, or None when it is discarded (counted in ``discards``)."""
        loaded = self.checked(path, DiscardCounter() if discards is None else discards, spec)
        if loaded is None or not loaded[1]:
            return None
        return Scenario(**loaded[0].__dict__, target=loaded[1][0])

    def load(self, item: Path, discards: DiscardCounter, spec: RolloutSpec | None) -> tuple[Recording, list[int]] | None:
        """The sequence on the grid ``t0 + k*dt``, k < spec.window, with the AGENT (index 0) as target; None when a
        rule of the data set rejects it (counted as ``sequence_too_short``, ``timestamp_gap``,
        ``agent_not_covering_grid``). Bad input raises a named error naming file and line."""
        if spec is None:
            raise DataSourceError("Argoverse 1 sequences are cut to the rollout window: pass a RolloutSpec")
        path = item
        self.stats["sequences"] += 1
        seq = self._read(path)

        def reject(reason: str) -> None:
            discards[reason] += 1
            self.stats[f"rejected:{reason}"] += 1

        w = spec.window
        ts = np.unique(seq.t)
        t0 = ts[0]
        grid = t0 + np.arange(w) * self.dt
        if grid[-1] > ts[-1] + self.edge_tolerance:
            return reject("sequence_too_short")
        # Only gaps that bracket grid points matter: later ones do not touch the resampled window.
        last = min(int(np.searchsorted(ts, grid[-1])) + 1, len(ts))
        gaps = np.diff(ts[:last])
        if len(gaps) and gaps.max() > self.max_gap:
            return reject("timestamp_gap")
        if len(gaps) and gaps.max() > 1.5 * self.dt:
            self.stats["irregular"] += 1
        off_grid = np.abs(grid[:, None] - ts[None, :last]).min(1).max()
        if off_grid > self.grid_tolerance:
            self.stats["resampled"] += 1

        # Agents: AGENT first, then AV, then OTHERS by track id (a stable order for the cache).
        a = len(seq.ids)
        pos = np.zeros((a, w, 2))
        valid = np.zeros((a, w), bool)
        for j, (lo, hi) in enumerate(zip(seq.starts[:-1], seq.starts[1:])):
            pos[j], valid[j] = self._resample(seq.t[lo:hi], seq.xy[lo:hi], grid)
        if not valid[0].all():
            return reject("agent_not_covering_grid")
        pos[~valid] = 0.0
        headings = motion_headings(pos, valid, self.heading_lag, self.heading_min_displacement)
        # AV1 has no velocity column: backward differences on the grid (0 at a track's first point), never the next
        # point, which lies in the future of a rollout step whose current time is that point's predecessor
        velocities, _ = causal_velocity(pos, valid, grid - t0)

        lanes = LaneMap.empty()
        if self.map_dir is not None:
            lanes = self._city_map(seq.city).crop(pos[0], spec.lane_radius + self.map_margin)
        recording = Recording(
            source_id=f"argoverse1/{self._split_of.get(path) or path.parent.name}/{path.stem}",
            dt=self.dt,
            positions=pos.astype(np.float32),
            headings=headings.astype(np.float32),
            velocities=velocities.astype(np.float32),
            valid=valid,
            sizes=np.tile(np.asarray(DEFAULT_SIZE, np.float32), (a, 1)),
            types=np.full(a, int(AgentType.VEHICLE), np.int8),
            agent_ids=seq.ids,
            lanes=lanes,
        )
        return recording, [0]

    def _resample(self, t: np.ndarray, xy: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Linear interpolation of one track (times ``t`` sorted) at ``grid`` (G,): positions (G, 2), validity (G,).

        Valid only inside the track's span (widened by ``edge_tolerance``, where the end value is taken) and not
        across a hole of the track longer than ``max_gap``.
        """
        inside = (grid >= t[0] - self.edge_tolerance) & (grid <= t[-1] + self.edge_tolerance)
        out = np.stack([np.interp(grid, t, xy[:, 0]), np.interp(grid, t, xy[:, 1])], -1)  # clamps at the ends
        if len(t) > 1:
            right = np.clip(np.searchsorted(t, grid), 1, len(t) - 1)
            left = right - 1
            hole = ((t[right] - t[left]) > self.max_gap) & (grid > t[0]) & (grid < t[-1])
            # Inside a hole only points next to an observation survive (as at the track's ends), with its value.
            near_left = hole & (grid - t[left] <= self.edge_tolerance)
            near_right = hole & ~near_left & (t[right] - grid <= self.edge_tolerance)
            out[near_left], out[near_right] = xy[left[near_left]], xy[right[near_right]]
            inside &= ~hole | near_left | near_right
        return out, inside

    # ---------------------------------------------------------------------------------------- reading
    def _read(self, path: Path) -> _Sequence:
        """Read and check one sequence; a named error says file, CSV line and what is wrong."""

        def bad(reason: str, msg: str, cls: type[BadRecordError] = BadSequenceError) -> BadRecordError:
            return cls(f"{path}: {msg}; fix the file or set data.source.on_bad_input=skip (counted by reason)", reason)

        df = read_csv_table(
            path, COLUMNS, "Argoverse 1 forecasting", dtype={"TRACK_ID": str, "OBJECT_TYPE": str, "CITY_NAME": str},
            hint="fix the file or set data.source.on_bad_input=skip (counted as bad_file:<reason>)",
        )  # fmt: skip
        vals = {}
        for c in ("TIMESTAMP", "X", "Y"):
            vals[c] = numeric_column(df, c)
        checks = [
            ("missing_value", lambda: ~np.isfinite(vals["TIMESTAMP"]), "TIMESTAMP"),
            ("missing_value", lambda: ~np.isfinite(vals["X"]), "X"),
            ("missing_value", lambda: ~np.isfinite(vals["Y"]), "Y"),
            ("missing_value", lambda: df["TRACK_ID"].isna().to_numpy(), "TRACK_ID"),
            ("unknown_object_type", lambda: ~df["OBJECT_TYPE"].isin(OBJECT_TYPES).to_numpy(), "OBJECT_TYPE"),
            ("missing_value", lambda: df["CITY_NAME"].isna().to_numpy(), "CITY_NAME"),
            ("absurd_coordinate", lambda: np.abs(vals["X"]) > self.max_abs_coordinate, "X"),
            ("absurd_coordinate", lambda: np.abs(vals["Y"]) > self.max_abs_coordinate, "Y"),
        ]
        for reason, mask_fn, column in checks:
            mask = mask_fn()
            if mask.any():
                row = int(np.flatnonzero(mask)[0])
                msg = (
                    f"line {row + 2} (TRACK_ID {df['TRACK_ID'].iloc[row]!r}): {reason.replace('_', ' ')} "
                    f"in column '{column}' ({str(df[column].iloc[row])!r})"
                )
                raise bad(reason, msg)
        # The official files list rows in time order, TIMESTAMP in seconds: rows out of order (swapped timestamps)
        # or another unit (nanoseconds collapse the 0.1 s grid onto one instant) are a damaged file.
        problem = time_axis_problem(vals["TIMESTAMP"], self.dt)
        if problem is not None:
            kind, row = problem
            if kind == "time_goes_back":
                raise bad(kind, f"line {row + 2} (TRACK_ID {df['TRACK_ID'].iloc[row]!r}): TIMESTAMP "
                                f"{float(vals['TIMESTAMP'][row])!r} is earlier than the line before; rows must be in time "
                                "order", BadTimeAxisError)  # fmt: skip
            step = float(np.median(np.diff(np.unique(vals["TIMESTAMP"]))))
            raise bad(kind, f"TIMESTAMP advances {step:g} per frame, but frames are ~{self.dt:g} s apart: the "
                            "column is not in seconds (nanoseconds?)", BadTimeAxisError)  # fmt: skip
        cities = df["CITY_NAME"].unique()
        if len(cities) != 1:
            raise bad("mixed_cities", f"rows name several cities {sorted(map(str, cities))}")
        tid = df["TRACK_ID"].to_numpy().astype(str)
        codes, uniq = pd.factorize(tid, sort=True)
        obj = df["OBJECT_TYPE"].to_numpy().astype(str)
        row_rank = np.select([obj == "AGENT", obj == "AV"], [0, 1], 2)  # unknown types were rejected above
        track_rank = np.full(len(uniq), 3)
        np.minimum.at(track_rank, codes, row_rank)
        changes = np.flatnonzero(track_rank[codes] != row_rank)
        if len(changes):
            row = int(changes[0])
            raise bad(
                "inconsistent_object_type", f"line {row + 2}: track {str(tid[row])!r} changes its OBJECT_TYPE"
            )
        if (track_rank == 0).sum() != 1:
            raise bad("agent_count", f"has {(track_rank == 0).sum()} AGENT track(s), expected exactly 1")
        # One sort by (agent rank, track id, time) gives every track as a contiguous, time-ordered slice.
        order_tracks = np.lexsort((np.arange(len(uniq)), track_rank))  # by rank, then id (uniq is sorted)
        new_code = np.empty(len(uniq), np.int64)
        new_code[order_tracks] = np.arange(len(uniq))
        c = new_code[codes]
        order = np.lexsort((vals["TIMESTAMP"], c))
        c, t = c[order], vals["TIMESTAMP"][order]
        xy = np.stack([vals["X"], vals["Y"]], -1)[order]
        same = c[1:] == c[:-1]
        dup = np.flatnonzero(same & (np.diff(t) == 0))
        if len(dup):
            row = int(order[dup[0] + 1])
            raise bad("duplicate_timestamp", f"line {row + 2} (TRACK_ID {str(tid[row])!r}): a second row for the "
                                             f"same track and TIMESTAMP {float(t[dup[0]])!r}")  # fmt: skip
        starts = np.concatenate([[0], np.flatnonzero(~same) + 1, [len(c)]])
        return _Sequence([str(uniq[k]) for k in order_tracks], starts, t, xy, str(cities[0]))

    def _city_map(self, city: str) -> CityLaneMap:
        if city not in self._maps:
            self._maps[city] = load_vector_map(city_map_path(self.map_dir, city), city)
        return self._maps[city]

    # ---------------------------------------------------------------------------------------- cache key
    def fingerprint(self) -> dict:
        maps = None
        if self.map_dir is not None:
            maps = [file_signature(p) for p in sorted(self.map_dir.glob("*.xml"))]
        return {
            "source": "argoverse1",
            "root": str(self.root),
            "splits": {s: {"count": len(f), "files": files_digest(f)} for s, f in self._split_files.items()},
            "map_dir": str(self.map_dir) if self.map_dir else None,
            "maps": maps,
            "settings": {
                "split_dirs": self.split_dirs, "val_fraction": self.val_fraction, "split_seed": self.split_seed,
                "limit_files": self.limit_files, "dt": self.dt, "max_gap": self.max_gap,
                "edge_tolerance": self.edge_tolerance, "heading_lag": self.heading_lag,
                "heading_min_displacement": self.heading_min_displacement, "map_margin": self.map_margin,
                "velocity": VELOCITY_METHOD, **self.shared_settings(),
            },
        }  # fmt: skip
