"""Argoverse 1.1 motion forecasting CSVs -> rollout samples of the AGENT (optionally with the HD vector map).

Each sequence is one ``<id>.csv`` with ``TIMESTAMP, TRACK_ID, OBJECT_TYPE, X, Y, CITY_NAME``: 50 frames, nominally
10 Hz (2 s observed + 3 s future). Timestamps are irregular in real files (jitter, and some sequences recorded at
3-5 Hz), so every track is resampled onto a regular ``dt`` grid anchored at the sequence's first timestamp
(linear interpolation inside the track's span, no extrapolation) and rows are never used as time indices.

The paper's closed-loop preprocessing keeps 1.6 s of history (16 points incl. the current one: ``history=15``) and
30 future steps, which leaves R=5 rollout steps 0.1 s apart in the 50 frames; the open-loop baseline uses the full
2 s (``history=19``, R=1). The last rollout step's current time is then the benchmark's observation end (t0+1.9 s).

Layout: the official ``<root>/{train,val}/data/*.csv`` (``split_dirs``), or one folder of CSVs split by a seeded
``val_fraction`` (the 300-sequence sample). HD maps (``map_dir``) are optional; without them lanes are empty.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import MISSING

from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec, build_rollout
from retrospect.data.scenario import AgentType, LaneMap, Scenario
from retrospect.data.sources.argoverse1_map import CityLaneMap, city_map_path, load_vector_map
from retrospect.data.sources.common import (
    CSV_READ_ERRORS,
    BadFileError,
    BadInputPolicy,
    BadRecordError,
    CorruptFileError,
    MissingColumnError,
    UnknownSplitError,
    existing_folder,
    file_signature,
    files_digest,
    finite_velocities,
    holdout_indices,
    motion_headings,
    natural_key,
    numeric_column,
)
from retrospect.errors import DataSourceError, NoScenariosError

log = logging.getLogger(__name__)

COLUMNS = ("TIMESTAMP", "TRACK_ID", "OBJECT_TYPE", "X", "Y", "CITY_NAME")
OBJECT_TYPES = ("AGENT", "AV", "OTHERS")
#: AV1 gives no object class or size; its forecasting tracks are predominantly vehicles.
DEFAULT_SIZE = (4.5, 2.0)


# A sequence CSV that cannot be parsed raises the shared CorruptFileError, one that lacks a column of the official
# schema MissingColumnError (both from .common); like BadSequenceError they carry a ``reason`` for the skip count.
class Argoverse1DataError(DataSourceError):
    """Bad Argoverse 1 input."""


class BadSequenceError(Argoverse1DataError, BadRecordError):
    """A row or the structure of a sequence is invalid (NaN, absurd coordinate, jump, AGENT count, city)."""


@dataclass
class Argoverse1SourceConfig:
    """Schema of ``data.source`` for Argoverse 1 (checked by Hydra at composition)."""

    _target_: str = "retrospect.data.sources.argoverse1.Argoverse1Source"
    root: str = MISSING
    split_dirs: dict[str, str] | None = (
        None  # e.g. {train: train/data, val: val/data}; None: val_fraction of root
    )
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
    on_bad_sequence: BadInputPolicy = BadInputPolicy.error
    max_coordinate: float = 1.0e6
    max_jump: float = 50.0  # m per grid step between consecutive observations of one track


CONFIG = Argoverse1SourceConfig


@dataclass(frozen=True)
class _Sequence:
    """One checked sequence. Track k (AGENT first, AV, OTHERS by id) is rows starts[k]:starts[k+1], by time."""

    ids: list[str]
    starts: np.ndarray
    t: np.ndarray
    xy: np.ndarray
    city: str


class Argoverse1Source:
    """Argoverse 1 forecasting sequences as rollouts of their AGENT; see the module docstring."""

    def __init__(
        self,
        root: str,
        split_dirs: dict[str, str] | None = None,
        val_fraction: float = 0.2,
        split_seed: int = 0,
        limit_files: int | None = None,
        map_dir: str | None = None,
        dt: float = 0.1,
        max_gap: float = 0.3,
        edge_tolerance: float = 0.05,
        grid_tolerance: float = 0.01,
        heading_lag: int = 5,
        heading_min_displacement: float = 0.5,
        map_margin: float = 10.0,
        on_bad_sequence: BadInputPolicy | str = BadInputPolicy.error,
        max_coordinate: float = 1.0e6,
        max_jump: float = 50.0,
    ) -> None:
        self.root = existing_folder(
            root, lambda folder: DataSourceError(f"Argoverse 1 root {folder} is not a folder; set data.source.root")
        )
        if not dt > 0 or not max_gap > 0 or heading_lag < 1:
            raise DataSourceError(
                f"need dt > 0, max_gap > 0, heading_lag >= 1 (got {dt}, {max_gap}, {heading_lag})"
            )
        if not 0.0 <= val_fraction <= 1.0:
            raise DataSourceError(f"data.source.val_fraction must lie in [0, 1], got {val_fraction}")
        self.split_dirs = dict(split_dirs) if split_dirs else None
        self.val_fraction = float(val_fraction)
        self.split_seed = int(split_seed)
        self.limit_files = limit_files
        self.map_dir = Path(map_dir).expanduser().resolve() if map_dir else None
        self.dt = float(dt)
        self.max_gap = float(max_gap)
        self.edge_tolerance = float(edge_tolerance)
        self.grid_tolerance = float(grid_tolerance)
        self.heading_lag = int(heading_lag)
        self.heading_min_displacement = float(heading_min_displacement)
        self.map_margin = float(map_margin)
        self.on_bad_sequence = BadInputPolicy(getattr(on_bad_sequence, "value", on_bad_sequence))
        self.max_coordinate = float(max_coordinate)
        self.max_jump = float(max_jump)
        self._maps: dict[str, CityLaneMap] = {}
        self._split_files = self._assign_splits()
        self.splits: tuple[str, ...] = tuple(self._split_files)
        #: per split: sequences, loaded, resampled, irregular, rejected:<reason>, rollouts (filled by ``rollouts``)
        self.stats: dict[str, Counter] = {s: Counter() for s in self.splits}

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
        self._check_split(split)
        return list(self._split_files[split])

    def _check_split(self, split: str) -> None:
        if split not in self._split_files:
            raise UnknownSplitError(
                f"Argoverse 1 source has no split {split!r}; available: {tuple(self._split_files)}"
            )

    # ---------------------------------------------------------------------------------------- rollouts
    def rollouts(
        self, split: str, spec: RolloutSpec, discards: DiscardCounter, seed: int
    ) -> Iterator[RolloutSample]:
        """One rollout per sequence (the AGENT's), in file order; rejected sequences are counted by reason.

        ``seed`` is unused: each sequence yields exactly one deterministic rollout and the split is fixed by
        ``split_seed``/``split_dirs``.
        """
        self._check_split(split)
        stats = self.stats[split] = Counter()
        for path in self._split_files[split]:
            stats["sequences"] += 1
            result = self.load_scenario(path, spec, stats, split)
            if isinstance(result, str):
                discards[result] += 1
                stats[f"rejected:{result}"] += 1
                continue
            stats["loaded"] += 1
            sample = build_rollout(result, spec, start=0)
            if isinstance(sample, str):
                discards[sample] += 1
                stats[f"rejected:{sample}"] += 1
                continue
            stats["rollouts"] += 1
            yield sample
        log.info("Argoverse 1 %s: %s", split, ", ".join(f"{k} {v}" for k, v in sorted(stats.items())))

    def load_scenario(self, path: Path, spec: RolloutSpec, stats: Counter | None = None,
                      split: str = "") -> Scenario | str:  # fmt: skip
        """The sequence on the grid ``t0 + k*dt``, k < spec.window, as a Scenario of the AGENT, or a reject reason.

        Reasons: ``bad_sequence:<what>`` (skip policy), ``sequence_too_short`` (the timestamps end before the
        grid), ``timestamp_gap`` (a gap > max_gap inside the needed span), ``agent_not_covering_grid``.
        """
        stats = Counter() if stats is None else stats
        try:
            seq = self._read(path)
        except (Argoverse1DataError, BadFileError) as err:
            if self.on_bad_sequence is BadInputPolicy.error:
                raise
            log.warning("skipping %s (on_bad_sequence=skip): %s", path, err)
            return f"bad_sequence:{getattr(err, 'reason', type(err).__name__)}"

        w = spec.window
        ts = np.unique(seq.t)
        t0 = ts[0]
        grid = t0 + np.arange(w) * self.dt
        if grid[-1] > ts[-1] + self.edge_tolerance:
            return "sequence_too_short"
        # Only gaps that bracket grid points matter: later ones do not touch the resampled window.
        last = min(int(np.searchsorted(ts, grid[-1])) + 1, len(ts))
        gaps = np.diff(ts[:last])
        if len(gaps) and gaps.max() > self.max_gap:
            return "timestamp_gap"
        if len(gaps) and gaps.max() > 1.5 * self.dt:
            stats["irregular"] += 1
        off_grid = np.abs(grid[:, None] - ts[None, :last]).min(1).max()
        if off_grid > self.grid_tolerance:
            stats["resampled"] += 1

        # Agents: AGENT first, then AV, then OTHERS by track id (a stable order for the cache).
        a = len(seq.ids)
        pos = np.zeros((a, w, 2))
        valid = np.zeros((a, w), bool)
        for j, (lo, hi) in enumerate(zip(seq.starts[:-1], seq.starts[1:])):
            pos[j], valid[j] = self._resample(seq.t[lo:hi], seq.xy[lo:hi], grid)
        if not valid[0].all():
            return "agent_not_covering_grid"
        pos[~valid] = 0.0
        headings = motion_headings(pos, valid, self.heading_lag, self.heading_min_displacement)
        velocities = finite_velocities(pos, valid, self.dt)

        lanes = LaneMap.empty()
        if self.map_dir is not None:
            lanes = self._city_map(seq.city).crop(pos[0], spec.lane_radius + self.map_margin)
        scenario = Scenario(
            source_id=f"argoverse1/{split or path.parent.name}/{path.stem}",
            dt=self.dt,
            positions=pos.astype(np.float32),
            headings=headings.astype(np.float32),
            velocities=velocities.astype(np.float32),
            valid=valid,
            sizes=np.tile(np.asarray(DEFAULT_SIZE, np.float32), (a, 1)),
            types=np.full(a, int(AgentType.VEHICLE), np.int8),
            agent_ids=seq.ids,
            lanes=lanes,
            target=0,
        )
        scenario.validate()
        return scenario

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

        def bad(reason: str, msg: str, cls: type[DataSourceError] = BadSequenceError) -> DataSourceError:
            err = cls(
                f"{path}: {msg}; fix the file or set data.source.on_bad_sequence=skip (counted by reason)"
            )
            err.reason = reason  # type: ignore[attr-defined]
            return err

        try:
            df = pd.read_csv(
                path, dtype={"TRACK_ID": str, "OBJECT_TYPE": str, "CITY_NAME": str}, skip_blank_lines=False
            )
        except CSV_READ_ERRORS as e:
            raise bad(
                "corrupt_file", f"cannot be parsed as CSV ({type(e).__name__}: {e})", CorruptFileError
            ) from e
        missing = [c for c in COLUMNS if c not in df.columns]
        if missing:
            raise bad("missing_column", f"missing column(s) {missing} of {list(COLUMNS)} (found {list(df.columns)})",
                      MissingColumnError)  # fmt: skip
        if df.empty:
            raise bad("empty", "has a header but no rows")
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
            ("absurd_coordinate", lambda: np.abs(vals["X"]) > self.max_coordinate, "X"),
            ("absurd_coordinate", lambda: np.abs(vals["Y"]) > self.max_coordinate, "Y"),
        ]
        for reason, mask_fn, column in checks:
            mask = mask_fn()
            if mask.any():
                row = int(np.flatnonzero(mask)[0])
                msg = (
                    f"line {row + 2} (TRACK_ID {df['TRACK_ID'].iloc[row]!r}): {reason.replace('_', ' ')} "
                    f"in column '{column}' ({df[column].iloc[row]!r})"
                )
                raise bad(reason, msg)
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
                "inconsistent_object_type", f"line {row + 2}: track {tid[row]!r} changes its OBJECT_TYPE"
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
            raise bad("duplicate_timestamp", f"line {row + 2} (TRACK_ID {tid[row]!r}): a second row for the same "
                                             f"track and TIMESTAMP {t[dup[0]]!r}")  # fmt: skip
        steps = np.maximum(np.diff(t) / self.dt, 1.0)
        dist = np.linalg.norm(np.diff(xy, axis=0), axis=-1)
        jump = np.flatnonzero(same & (dist > self.max_jump * steps))
        if len(jump):
            row = int(order[jump[0] + 1])
            msg = (
                f"line {row + 2} (TRACK_ID {tid[row]!r}): the track jumps {dist[jump[0]]:.1f} m from its previous "
                f"observation (limit {self.max_jump:g} m per {self.dt:g} s step)"
            )
            raise bad("position_jump", msg)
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
                "on_bad_sequence": self.on_bad_sequence.value, "max_coordinate": self.max_coordinate,
                "max_jump": self.max_jump,
            },
        }  # fmt: skip

