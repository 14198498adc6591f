"""Statistics of the tables: mean ± std over training seeds, paired bootstrap intervals of differences."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retrospect.errors import RetrospectError

# What a sweep's ``bootstrap`` key may name: the unit its intervals resample. Rollouts by default; whole tracks where
# a track's windows overlap in time (nuScenes: a window at every sample), so its windows are not counted as independent.
BY_SCENARIO, BY_TRACK = "scenario", "track"
BOOTSTRAP_UNITS = (BY_SCENARIO, BY_TRACK)


class PairingError(RetrospectError, ValueError):
    """Two runs compared scenario by scenario were not evaluated on the same scenarios."""


class NonFiniteError(RetrospectError, ValueError):
    """A run's per-scenario minADE holds NaN or inf: its evaluation is broken, no interval can be drawn from it."""


def mean_std(values: list[float]) -> tuple[float, float, int]:
    """Mean, sample standard deviation (0 for a single seed) and the number of seeds."""
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0, len(a)


def load_per_scenario(run_dir: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(source ids (S,), minADE per step (S, R)) of a run, or None when it has no per_scenario.npz."""
    path = Path(run_dir) / "per_scenario.npz"
    if not path.is_file():
        return None
    with np.load(path) as d:
        return d["source_ids"], d["minADE"]


def paired_differences(pairs: list[tuple[Path, Path]] | None, step: int = -1) -> np.ndarray | None:
    """Per scenario, ``model - baseline`` minADE at ``step``, averaged over the seed pairs (same scenarios); None
    where there are no pairs or a run's per-scenario file is missing."""
    if not pairs:
        return None
    diffs, ids = [], None
    for model_dir, base_dir in pairs:
        a, b = load_per_scenario(model_dir), load_per_scenario(base_dir)
        if a is None or b is None:
            return None
        if not np.array_equal(a[0], b[0]) or (ids is not None and not np.array_equal(ids, a[0])):
            raise PairingError(f"{model_dir} and {base_dir} were evaluated on different scenarios; "
                               "compare runs on the same data and split")  # fmt: skip
        for run_dir, (_, errors) in ((model_dir, a), (base_dir, b)):
            if bad := int((~np.isfinite(errors[:, step])).sum()):
                raise NonFiniteError(f"{run_dir}/per_scenario.npz: minADE of {bad} of {len(errors)} scenarios is not "
                                     "finite at the step compared; evaluate that run again")  # fmt: skip
        ids = a[0]
        diffs.append(a[1][:, step].astype(float) - b[1][:, step].astype(float))
    return np.mean(diffs, axis=0)


def change_of_differences(shifted: list[tuple[Path, Path]], reference: list[tuple[Path, Path]],
                          step: int = -1) -> np.ndarray | None:  # fmt: skip
    """Per scenario, the paired difference ``model - baseline`` of the ``shifted`` runs (e.g. out of distribution)
    minus that of the ``reference`` runs (in distribution), all on the same scenarios: how the model's edge over its
    baseline changes under the shift."""
    a, b = paired_differences(shifted, step), paired_differences(reference, step)
    if a is None or b is None:
        return None
    one, two = shifted[0][0], reference[0][0]
    if not np.array_equal(load_per_scenario(one)[0], load_per_scenario(two)[0]):
        raise PairingError(f"{one} and {two} were evaluated on different scenarios; compare a shift on the same data "
                           "and split")  # fmt: skip
    return a - b


@dataclass
class Interval:
    mean: float
    low: float
    high: float

    @property
    def contains_zero(self) -> bool:
        return self.low <= 0.0 <= self.high


def bounds(iv: Interval) -> str:
    """An interval's bounds in metres, marked where it contains 0."""
    return f"[{iv.low:+.3f}, {iv.high:+.3f}]" + (" (contains 0)" if iv.contains_zero else "")


def interval_text(iv: Interval) -> str:
    """An interval's mean and bounds in metres (a table cell)."""
    return f"{iv.mean:+.3f} {bounds(iv)}"


def track_ids(source_ids: np.ndarray) -> np.ndarray:
    """The track of each rollout (its source id without the window's ``@<step>``)."""
    return np.array([str(i).rpartition("@")[0] or str(i) for i in source_ids])


def bootstrap_interval(diff: np.ndarray, level: float = 0.95, resamples: int = 2000, seed: int = 0,
                       clusters: np.ndarray | None = None) -> Interval:  # fmt: skip
    """Percentile bootstrap interval of the mean of paired per-scenario differences: scenarios resampled, or with
    ``clusters`` (a label per scenario, e.g. ``track_ids``) whole clusters, for windows that overlap in time."""
    if not np.isfinite(diff).all():
        raise NonFiniteError(f"{int((~np.isfinite(diff)).sum())} of {len(diff)} paired differences are not finite")
    rng = np.random.default_rng(seed)
    if clusters is None:
        idx = rng.integers(0, len(diff), size=(resamples, len(diff)))
        means = diff[idx].mean(axis=1)
    else:  # the mean over the rollouts of the drawn clusters
        _, label = np.unique(clusters, return_inverse=True)
        sums, counts = np.bincount(label, weights=diff), np.bincount(label)
        idx = rng.integers(0, len(sums), size=(resamples, len(sums)))
        means = sums[idx].sum(axis=1) / counts[idx].sum(axis=1)
    tail = (1 - level) / 2
    return Interval(float(diff.mean()), float(np.quantile(means, tail)), float(np.quantile(means, 1 - tail)))


def _rank_correlations(x: np.ndarray, ys: list[np.ndarray], resamples: int, seed: int) -> tuple[list[float], np.ndarray]:
    """Spearman's rho of ``x`` with each of ``ys`` and, per bootstrap resample of the pairs (their ranks kept: each
    resample's correlation is Pearson's of the ranks it drew), the same rhos: (rhos, array (resamples, len(ys)))."""
    from scipy.stats import rankdata

    arrays = [np.asarray(a, float) for a in (x, *ys)]
    if any(len(a) != len(arrays[0]) for a in arrays) or len(arrays[0]) < 3:
        raise PairingError(f"a rank correlation needs at least 3 pairs of equal length, got {[len(a) for a in arrays]}")
    if bad := sum(int((~np.isfinite(a)).sum()) for a in arrays):
        raise NonFiniteError(f"{bad} values of a rank correlation are not finite")
    ranks = [rankdata(a) for a in arrays]
    if any(r.min() == r.max() for r in ranks):  # a constant has no rank correlation
        return [float("nan")] * len(ys), np.full((resamples, len(ys)), np.nan)
    idx = np.random.default_rng(seed).integers(0, len(arrays[0]), size=(resamples, len(arrays[0])))
    drawn = [r[idx] - r[idx].mean(axis=1, keepdims=True) for r in ranks]
    with np.errstate(invalid="ignore", divide="ignore"):  # a resample of constant ranks has no correlation
        rhos = [(drawn[0] * d).sum(axis=1) / np.sqrt((drawn[0] ** 2).sum(axis=1) * (d * d).sum(axis=1)) for d in drawn[1:]]
    return [float(np.corrcoef(ranks[0], r)[0, 1]) for r in ranks[1:]], np.stack(rhos, axis=1)


def _percentiles(mean: float, draws: np.ndarray, level: float) -> Interval:
    tail = (1 - level) / 2
    if np.isnan(mean):
        return Interval(mean, mean, mean)
    return Interval(mean, float(np.nanquantile(draws, tail)), float(np.nanquantile(draws, 1 - tail)))


def rank_correlation_interval(x: np.ndarray, y: np.ndarray, level: float = 0.95, resamples: int = 2000,
                              seed: int = 0) -> Interval:  # fmt: skip
    """Spearman's rank correlation of paired values with a percentile bootstrap interval (pairs resampled, their
    ranks kept); NaN where one side is constant."""
    (rho,), draws = _rank_correlations(x, [y], resamples, seed)
    return _percentiles(rho, draws[:, 0], level)


def rank_correlation_difference_interval(x: np.ndarray, y: np.ndarray, z: np.ndarray, level: float = 0.95,
                                         resamples: int = 2000, seed: int = 0) -> Interval:  # fmt: skip
    """rho(x, y) - rho(x, z) over the same triples, with a paired bootstrap interval (the triples resampled)."""
    (a, b), draws = _rank_correlations(x, [y, z], resamples, seed)
    return _percentiles(a - b, draws[:, 0] - draws[:, 1], level)
