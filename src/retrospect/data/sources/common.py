"""Pieces shared by the real-data adapters (INTERACTION, Argoverse 1/2, nuScenes, ScenarioNet).

One implementation each of: the data-source error classes, the ``on_bad_*: error|skip`` policy, file checks and
fingerprints, split assignment, coordinate checks, finite-difference kinematics (velocity, heading from motion),
lane-map helpers (turn direction from geometry, cropping, a lanes-in-radius index) and the loop that cuts rollouts
from a list of recordings. What is specific to one data set (its file format, its schema, its messages) stays in
its adapter.
"""

from __future__ import annotations

import hashlib
import logging
import math
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from enum import Enum
from pathlib import Path
from typing import TypeVar

import numpy as np
import pandas as pd

from retrospect.data.lanes import resample_polyline
from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec, cut_rollouts
from retrospect.data.scenario import LANE_ATTRIBUTES, AgentType, LaneMap, Recording
from retrospect.errors import DataSourceError

log = logging.getLogger(__name__)

# --------------------------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------------------------


class BadFileError(DataSourceError):
    """A data file is missing, truncated, corrupt or lacks a mandatory key/column; names the file."""


class CorruptFileError(BadFileError):
    """A data file cannot be read at all (truncated archive, parse error, wrong encoding)."""


class MissingColumnError(BadFileError):
    """A data file lacks a column (or top-level key) of its schema."""


class BadRecordError(DataSourceError):
    """A record (track, row, annotation, map feature) of a data file is malformed; names file and key/row."""


class SplitError(DataSourceError):
    """A split is unknown, or split lists name scenarios that do not exist."""


class UnknownSplitError(SplitError):
    """A split name the source does not provide."""


class MissingExtraError(DataSourceError, ImportError):
    """An optional dependency of a source (an extra such as ``retrospect[nuscenes]``) is not installed."""


# --------------------------------------------------------------------------------------------------------------
# Settings and the bad-input policy
# --------------------------------------------------------------------------------------------------------------


class BadInputPolicy(str, Enum):
    """What to do with bad input: raise a named error, or drop it and count it in the discards by reason."""

    error = "error"
    skip = "skip"


BAD_POLICIES: tuple[str, ...] = tuple(p.value for p in BadInputPolicy)


def check_choice(name: str, value: str, allowed: tuple[str, ...]) -> str:
    """``value`` if it is one of ``allowed``, else a named error about ``data.source.<name>``."""
    if value not in allowed:
        raise DataSourceError(f"data.source.{name}={value!r} is not one of {allowed}; set it to one of them")
    return value


class BadPolicy:
    """Applies ``on_bad_*: error|skip``: raise the error, or count it under ``<prefix>:<reason>`` and go on."""

    def __init__(self, policy: str, discards: DiscardCounter, prefix: str) -> None:
        self.skip = policy == "skip"  # BadInputPolicy.skip compares equal too (a str enum)
        self.discards = discards
        self.prefix = prefix

    def __call__(self, error: DataSourceError, reason: str) -> None:
        if not self.skip:
            raise error
        self.discards[f"{self.prefix}:{reason}"] += 1
        log.debug("skipped (%s): %s", reason, error)


# --------------------------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------------------------

#: What reading a (possibly gzipped) CSV with pandas raises on a truncated, corrupt or mis-encoded file.
CSV_READ_ERRORS: tuple[type[BaseException], ...] = (
    EOFError,
    OSError,
    zlib.error,
    UnicodeDecodeError,
    pd.errors.ParserError,
    pd.errors.EmptyDataError,
)


def existing_folder(path: str, error: Callable[[Path], DataSourceError]) -> Path:
    """``path`` expanded and resolved; ``error(resolved)`` is raised when it is not a folder."""
    folder = Path(path).expanduser().resolve()
    if not folder.is_dir():
        raise error(folder)
    return folder


def file_signature(path: Path) -> dict:
    """What identifies a file's content for a cache key without reading it: path, size, modification time."""
    st = path.stat()
    return {"path": str(path), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def files_digest(files: Iterable[Path]) -> str:
    """One hash of the names, sizes and modification times of many files (splits of ~10^5 files)."""
    h = hashlib.sha256()
    for p in files:
        st = p.stat()
        h.update(f"{p.name}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.hexdigest()


def natural_key(name: str) -> tuple[int, int, str]:
    """Sort key that puts digit strings in numeric order ("2" before "10"), then the others by text."""
    return (0, int(name), "") if name.isdigit() else (1, 0, name)


def numeric_column(df: pd.DataFrame, column: str) -> np.ndarray:
    """A column as float64 (N,); text that is not a number becomes NaN (flagged as a missing value by callers)."""
    col = df[column] if pd.api.types.is_numeric_dtype(df[column]) else pd.to_numeric(df[column], errors="coerce")
    return col.to_numpy(np.float64)


# --------------------------------------------------------------------------------------------------------------
# Splits
# --------------------------------------------------------------------------------------------------------------


def check_split(split: str, splits: tuple[str, ...], source: str) -> None:
    """A named error when ``split`` is not one of the ``source``'s ``splits``."""
    if split not in splits:
        raise UnknownSplitError(f"unknown split {split!r}; this {source} source has splits {splits}")


def stable_fraction(key: str) -> float:
    """A number in [0, 1) that depends only on ``key`` (not on Python's hash seed)."""
    return int(hashlib.sha1(key.encode()).hexdigest()[:13], 16) / 16**13


def assign_splits(
    ids: list[str], split_lists: dict[str, list[str]], split_fractions: dict[str, float], where: str
) -> dict[str, str]:
    """Map each scenario id to a split: explicit ``split_lists`` first, then ``split_fractions`` by stable hash.

    Ids in no list and with no fractions configured are left out (not in the returned dict).
    """
    known = set(ids)
    out: dict[str, str] = {}
    for split, names in split_lists.items():
        missing = sorted(set(names) - known)
        if missing:
            raise SplitError(
                f"{where}: split_lists.{split} names scenarios that are not there: {missing[:5]}"
                f"{' ...' if len(missing) > 5 else ''}; fix the ids (file stems / log ids) or the root"
            )
        for n in names:
            if out.get(n, split) != split:
                raise SplitError(f"{where}: scenario {n!r} is listed in both split {out[n]!r} and {split!r}")
            out[n] = split
    fractions = {k: float(v) for k, v in split_fractions.items() if float(v) > 0}
    total = sum(fractions.values())
    if fractions:
        bounds = np.cumsum(list(fractions.values())) / total
        names = list(fractions)
        for i in ids:
            if i not in out:
                out[i] = names[min(int(np.searchsorted(bounds, stable_fraction(i), side="right")), len(names) - 1)]
    return out


def holdout_indices(n: int, fraction: float, seed: int | Sequence[int]) -> set[int]:
    """Indices of the ``fraction`` of ``n`` items held out (e.g. for validation), drawn with ``seed``.

    ``round(fraction * n)`` of them, but at least 1 and at most n - 1 when 0 < fraction < 1 and n >= 2, so both
    sides get an item whenever they can.
    """
    n_val = round(fraction * n)
    if 0 < fraction < 1 and n >= 2:
        n_val = min(max(n_val, 1), n - 1)
    return set(np.random.default_rng(seed).permutation(n)[:n_val].tolist())


# --------------------------------------------------------------------------------------------------------------
# Value checks
# --------------------------------------------------------------------------------------------------------------


def coordinate_problem(values: np.ndarray, limit: float) -> str | None:
    """'non_finite' or 'absurd_coordinate' when some value is NaN/inf or beyond ``limit`` metres, else None."""
    if not np.isfinite(values).all():
        return "non_finite"
    if values.size and np.abs(values).max() > limit:
        return "absurd_coordinate"
    return None


def first_bad_step(values: np.ndarray, valid: np.ndarray, limit: float) -> int:
    """Index of the first valid row of ``values`` (T, ...) that is non-finite or beyond ``limit``."""
    rows = values.reshape(values.shape[0], -1)
    bad = (~np.isfinite(rows).all(1) | (np.abs(np.nan_to_num(rows)) > limit).any(1)) & valid
    return int(np.argmax(bad)) if bad.any() else -1


def whole_multiple(dt: float, step: float, tolerance: float = 1e-6) -> int | None:
    """k when ``dt`` is k >= 1 times ``step`` (within ``tolerance`` in units of ``step``), else None."""
    ratio = dt / step
    k = round(ratio)
    return k if k >= 1 and abs(ratio - k) <= tolerance else None


# --------------------------------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------------------------------


def finite_difference_velocity(positions: np.ndarray, valid: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Velocities (A, T, 2) from positions (A, T, 2): central differences where both neighbours are valid,
    one-sided at track ends and gaps, zero for isolated points. ``times`` (T,) seconds."""
    vel = np.zeros_like(positions, dtype=np.float64)
    if positions.shape[1] < 2:
        return vel
    dt_fwd = np.diff(times)  # (T-1,)
    fwd = np.diff(positions, axis=1) / dt_fwd[None, :, None]  # (A, T-1, 2)
    ok_fwd = valid[:, 1:] & valid[:, :-1]
    has_next = np.zeros_like(valid)
    has_prev = np.zeros_like(valid)
    has_next[:, :-1] = ok_fwd
    has_prev[:, 1:] = ok_fwd
    nxt = np.zeros_like(vel)
    prv = np.zeros_like(vel)
    nxt[:, :-1] = fwd
    prv[:, 1:] = fwd
    both = has_next & has_prev
    vel[both] = (0.5 * (nxt + prv))[both]
    vel[has_next & ~has_prev] = nxt[has_next & ~has_prev]
    vel[has_prev & ~has_next] = prv[has_prev & ~has_next]
    vel[~valid] = 0.0
    return vel


def finite_velocities(pos: np.ndarray, valid: np.ndarray, dt: float) -> np.ndarray:
    """Causal velocity (A, T, 2) on a regular ``dt`` grid: backward differences; the first point of a track (or
    after a hole) looks one step ahead. Zero at invalid steps and for isolated points."""
    vel = np.zeros_like(pos)
    back = valid[:, 1:] & valid[:, :-1]
    d = (pos[:, 1:] - pos[:, :-1]) / dt
    vel[:, 1:][back] = d[back]
    start = valid.copy()
    start[:, 1:] &= ~valid[:, :-1]
    fwd = start[:, :-1] & valid[:, 1:]
    vel[:, :-1][fwd] = d[fwd]
    return np.where(valid[..., None], vel, 0.0)


def held_headings(direction: np.ndarray, informative: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Heading (A, T) of ``direction`` (A, T, 2) at ``informative`` steps, held through the others.

    Each step takes the heading of the latest informative step at or before it; before the first one it is 0
    (unknown, world x-axis) rather than borrowed from later motion, which would leak the future into the rollout
    frame of a target that starts stationary. 0 where not ``valid``. Keeps ``direction``'s float dtype.
    """
    t = valid.shape[1]
    h = np.where(informative, np.arctan2(direction[..., 1], direction[..., 0]), 0.0)
    last = np.maximum.accumulate(np.where(informative, np.arange(t)[None], -1), axis=1)
    h = np.where(last >= 0, np.take_along_axis(h, np.maximum(last, 0), axis=1), 0.0)
    return np.where(valid, h, 0.0)


def motion_headings(pos: np.ndarray, valid: np.ndarray, lag: int, min_displacement: float) -> np.ndarray:
    """Heading (A, T) from the displacement over the last ``lag`` steps (fewer at a track's start), causal.

    Where an agent moved less than ``min_displacement`` the previous heading is kept (see ``held_headings``).
    """
    a, t = valid.shape
    disp = np.zeros((a, t, 2))
    have = np.zeros((a, t), bool)
    for off in range(lag, 0, -1):  # the longest available look-back wins
        cand = valid[:, off:] & valid[:, :-off] & ~have[:, off:]
        d = pos[:, off:] - pos[:, :-off]
        disp[:, off:][cand] = d[cand]
        have[:, off:] |= cand
    informative = have & (np.linalg.norm(disp, axis=-1) >= min_displacement)
    return held_headings(disp, informative, valid)


# --------------------------------------------------------------------------------------------------------------
# Lanes
# --------------------------------------------------------------------------------------------------------------


def lane_turn_direction(line: np.ndarray, threshold_deg: float = 30.0) -> int:
    """-1 right, 0 straight, 1 left: heading change between the first and last fifth of the centerline."""
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    if len(seg) == 0 or seg.sum() < 1e-3:
        return 0
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]

    def point(at: float) -> np.ndarray:
        return np.array([np.interp(at, s, line[:, 0]), np.interp(at, s, line[:, 1])])

    a, b = point(0.2 * total) - point(0.0), point(total) - point(0.8 * total)
    change = math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])
    change = (change + math.pi) % (2 * math.pi) - math.pi
    if change > math.radians(threshold_deg):
        return 1
    if change < -math.radians(threshold_deg):
        return -1
    return 0


def lanes_from_lists(lines: list[np.ndarray], attrs: list[list[float]], ids: list[str]) -> LaneMap:
    """A LaneMap from parallel lists (centerlines (n_i, 2), ``LANE_ATTRIBUTES`` rows, ids); empty when no lanes."""
    if not lines:
        return LaneMap.empty()
    return LaneMap(lines, np.asarray(attrs, np.float32).reshape(-1, len(LANE_ATTRIBUTES)), ids)


def subset_lanes(lanes: LaneMap, keep: Sequence[int] | np.ndarray) -> LaneMap:
    """The lanes at indices ``keep``, in that order."""
    return LaneMap(
        [lanes.centerlines[i] for i in keep],
        lanes.attributes[keep].astype(np.float32).reshape(len(keep), len(LANE_ATTRIBUTES)),
        [lanes.ids[i] for i in keep],
    )


def crop_lanes(lanes: LaneMap, points: np.ndarray, radius: float) -> LaneMap:
    """Keep the lanes that pass within about ``radius`` of some of ``points`` (M, 2).

    Conservative grid test (cells of size ``radius``, 3x3 neighbourhood): every lane within ``radius`` is kept, a
    few slightly farther ones may be too (``build_rollout`` selects exactly per step afterwards).
    """
    if len(lanes) == 0:
        return lanes
    if len(points) == 0:
        return LaneMap.empty()
    cell = max(float(radius), 1.0)

    def keys(cells: np.ndarray) -> np.ndarray:
        return cells[:, 0].astype(np.int64) * 4_000_037 + cells[:, 1].astype(np.int64)

    occupied = np.unique(np.floor(points / cell).astype(np.int64), axis=0)
    offsets = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)], np.int64)
    near = np.unique(keys((occupied[:, None, :] + offsets[None]).reshape(-1, 2)))
    keep = []
    for i, line in enumerate(lanes.centerlines):
        dense = resample_polyline(np.asarray(line, np.float64), cell / 2)  # long straight lanes have few vertices
        if np.isin(keys(np.floor(dense / cell).astype(np.int64)), near).any():
            keep.append(i)
    return subset_lanes(lanes, keep)


class LaneIndex:
    """All lanes of a large map (a city, a nuScenes location) with their points densified once, for fast exact
    "lanes within radius of these few points" queries (like the devkits' lanes-in-radius helpers)."""

    def __init__(self, lanes: LaneMap, spacing: float = 2.0) -> None:
        self.lanes = lanes
        dense = [resample_polyline(np.asarray(line, np.float64), spacing) for line in lanes.centerlines]
        self.points = np.concatenate(dense) if dense else np.zeros((0, 2))
        self.owner = np.concatenate([np.full(len(d), i) for i, d in enumerate(dense)]) if dense else np.zeros(0, int)
        self.spacing = spacing

    def near(self, query: np.ndarray, radius: float) -> LaneMap:
        """Lanes with a (densified) point within ``radius`` (+ half the spacing) of one of ``query`` (M, 2)."""
        if len(self.points) == 0 or len(query) == 0:
            return LaneMap.empty()
        r = radius + self.spacing / 2
        lo, hi = query.min(0) - r, query.max(0) + r
        cand = np.flatnonzero(((self.points >= lo) & (self.points <= hi)).all(1))
        if len(cand) == 0:
            return LaneMap.empty()
        d = np.linalg.norm(self.points[cand, None, :] - query[None], axis=-1).min(1)
        return subset_lanes(self.lanes, np.unique(self.owner[cand[d <= r]]))


def lane_crop_radius(spec: RolloutSpec) -> float:
    """Radius around target positions within which a lane can matter to ``build_rollout`` (plus one segment)."""
    return spec.lane_radius + spec.lane_points * spec.lane_spacing


# --------------------------------------------------------------------------------------------------------------
# Targets and rollouts
# --------------------------------------------------------------------------------------------------------------

_ROAD_USERS = frozenset({int(AgentType.VEHICLE), int(AgentType.PEDESTRIAN), int(AgentType.CYCLIST)})


def targets_by_type(types: np.ndarray, vehicles_only: bool) -> list[int]:
    """Indices of the agents that may be targets: vehicles, or all road users (vehicles, pedestrians, cyclists)."""
    allowed = {int(AgentType.VEHICLE)} if vehicles_only else _ROAD_USERS
    return [i for i in range(len(types)) if int(types[i]) in allowed]


Item = TypeVar("Item")


def cut_loaded(
    items: Iterable[Item],
    load: Callable[[Item], tuple[Recording, list[int]]],
    spec: RolloutSpec,
    discards: DiscardCounter,
    *,
    on_bad_file: str,
    hop: int | None,
    min_target_displacement: float,
    never_skip: tuple[type[BaseException], ...] = (),
) -> Iterator[RolloutSample]:
    """Rollouts of each item's recording, in order: ``load(item)`` -> (recording, target indices) -> ``cut_rollouts``.

    A ``BadFileError`` from ``load`` is raised or, with ``on_bad_file=skip``, counted as ``bad_file:unreadable``;
    errors in ``never_skip`` are always raised. An item without targets counts as ``no_target_in_scenario``.
    """
    bad_file = BadPolicy(on_bad_file, discards, "bad_file")
    for item in items:
        try:
            recording, targets = load(item)
        except never_skip:
            raise
        except BadFileError as e:
            bad_file(e, "unreadable")
            continue
        if not targets:
            discards["no_target_in_scenario"] += 1
            continue
        yield from cut_rollouts(
            recording, spec, discards, hop=hop, targets=targets, min_target_displacement=min_target_displacement
        )
