"""Statistics of the tables: mean ± std over training seeds, paired bootstrap intervals of differences."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retrospect.errors import RetrospectError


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


def paired_differences(pairs: list[tuple[Path, Path]], step: int = -1) -> np.ndarray | None:
    """Per scenario, ``model - baseline`` minADE at ``step``, averaged over the seed pairs (same scenarios)."""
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


def bootstrap_interval(diff: np.ndarray, level: float = 0.95, resamples: int = 2000, seed: int = 0) -> Interval:
    """Percentile bootstrap interval of the mean of paired per-scenario differences (scenarios resampled)."""
    if not np.isfinite(diff).all():
        raise NonFiniteError(f"{int((~np.isfinite(diff)).sum())} of {len(diff)} paired differences are not finite")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(diff), size=(resamples, len(diff)))
    means = diff[idx].mean(axis=1)
    tail = (1 - level) / 2
    return Interval(float(diff.mean()), float(np.quantile(means, tail)), float(np.quantile(means, 1 - tail)))


def rank_correlation_interval(x: np.ndarray, y: np.ndarray, level: float = 0.95, resamples: int = 2000,
                              seed: int = 0) -> Interval:  # fmt: skip
    """Spearman's rank correlation of paired values with a percentile bootstrap interval (pairs resampled, their
    ranks kept: the correlation of each resample is Pearson's of the ranks it drew); NaN where one side is constant."""
    from scipy.stats import rankdata

    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) != len(y) or len(x) < 3:
        raise PairingError(f"a rank correlation needs at least 3 pairs of equal length, got {len(x)} and {len(y)}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise NonFiniteError(f"{int((~np.isfinite(x)).sum() + (~np.isfinite(y)).sum())} values of a rank correlation "
                             "are not finite")  # fmt: skip
    rx, ry = rankdata(x), rankdata(y)
    idx = np.random.default_rng(seed).integers(0, len(x), size=(resamples, len(x)))
    a, b = rx[idx], ry[idx]
    a, b = a - a.mean(axis=1, keepdims=True), b - b.mean(axis=1, keepdims=True)
    if rx.min() == rx.max() or ry.min() == ry.max():  # a constant has no rank correlation
        return Interval(float("nan"), float("nan"), float("nan"))
    with np.errstate(invalid="ignore", divide="ignore"):  # a resample of constant ranks has no correlation
        rhos = (a * b).sum(axis=1) / np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    tail = (1 - level) / 2
    rho = float(np.corrcoef(rx, ry)[0, 1])
    return Interval(rho, float(np.nanquantile(rhos, tail)), float(np.nanquantile(rhos, 1 - tail)))
