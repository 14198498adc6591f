"""What the retrospection gain follows: the hidden driver of each SUMO validation target.

SUMO's drivers differ in traits the model never sees (speed factor, headway, acceleration, imperfection: the vType
of ``data/sources/sumo/demand.py``), and they persist over a vehicle's trip: the systematic error the error buffer is
meant to pick up. Two tests of that premise on every rung of the budget ladder, per validation scenario, from the
runs' ``per_scenario.npz`` and the drivers file the data command writes (``python -m retrospect.data data=sumo
drivers=<file>``: one row per validation sample):

* Spearman's rho of a trait with the baseline's final-step minADE and with each head's gain (baseline minus head);
* **the same driver again**: rho of the gains of one vehicle's first two windows (``data.source.hop`` steps apart),
  against pairs of windows of two different vehicles of the same network (the control), and their difference with
  a paired interval. A correction of the driver's own habits repeats in the driver's next window; one of the
  situation does not.

And for any table with several training seeds, whether a scenario's gain repeats across seeds (``seed_agreement``):
a gain that belongs to the scenario repeats; one that belongs to the trained predictor's own errors need not.
"""

from __future__ import annotations

from collections import defaultdict
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd

from retrospect.data.rollout import split_sample_id
from retrospect.errors import RetrospectError
from retrospect.tables import figures
from retrospect.tables.stats import (
    Interval,
    PairingError,
    bootstrap_interval,
    interval_text,
    load_per_scenario,
    rank_correlation_difference_interval,
    rank_correlation_interval,
)

#: The file under a sweep's results directory (``<results_dir>/<into>/``) that holds its data's hidden drivers.
DRIVERS_FILE = "drivers.csv"

#: The traits correlated, with their column titles.
TRAITS = {"speed_factor": "speed factor", "tau": "headway τ", "accel": "acceleration", "decel": "deceleration",
          "sigma": "imperfection σ"}  # fmt: skip


def drivers_arguments(overrides: list[str], common: list[str], path: Path) -> list[str]:
    """The data command's arguments that write a sweep's drivers file: the data options among the profile's common
    overrides (the same data the runs saw), then the sweep's ``drivers`` overrides."""
    return [*(o for o in common if o.startswith("data.")), *overrides, f"drivers={path}"]


class DriversFileError(RetrospectError, KeyError):
    """The drivers file lacks columns or scenarios of the runs it is read with."""


def read_drivers(path: Path) -> pd.DataFrame:
    """The drivers file, indexed by sample id; its columns checked."""
    table = pd.read_csv(path, index_col="source_id")
    missing = sorted({*TRAITS, "vehicle", "recording"} - set(table.columns))
    if missing:
        raise DriversFileError(f"{path} lacks the columns {missing}; write it again with `python -m retrospect.data "
                               "data=<its data> drivers=<file>`")  # fmt: skip
    return table


def final_step(run_dir: Path) -> pd.Series | None:
    """Final-step minADE per scenario of a run, or None when it has no per_scenario.npz."""
    loaded = load_per_scenario(run_dir)
    return None if loaded is None else pd.Series(loaded[1][:, -1].astype(float), index=loaded[0])


def window_pairs(drivers: pd.DataFrame, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample ids of each vehicle's first two windows (``first``, ``again``), and for each pair the second window of
    another vehicle of the same recording (``other``: a random derangement within the recording; pairs alone in
    their recording are left out of all three)."""
    start = [split_sample_id(i)[1] for i in drivers.index]
    ordered = drivers.assign(start=start).sort_values(["vehicle", "start"])
    windows = ordered.groupby("vehicle", sort=True)
    two = [(g.index[0], g.index[1], g["recording"].iloc[0]) for _, g in windows if len(g) >= 2]
    by_recording: dict[str, list[tuple[str, str]]] = defaultdict(list)
    for first, again, recording in two:
        by_recording[recording].append((first, again))
    rng = np.random.default_rng(seed)
    rows = []
    for recording in sorted(by_recording):
        pairs = by_recording[recording]
        if len(pairs) < 2:
            continue
        order = rng.permutation(len(pairs))
        partner = {order[i]: order[(i + 1) % len(pairs)] for i in range(len(pairs))}  # a cycle: never itself
        rows += [(first, again, pairs[partner[i]][1]) for i, (first, again) in enumerate(pairs)]
    first, again, other = (np.array(c, dtype=object) for c in zip(*rows, strict=True)) if rows else ([], [], [])
    return first, again, other


def _cell(iv: Interval) -> str:
    if np.isnan(iv.mean):  # a constant trait (one driver type) or constant values
        return "-"
    mark = "" if iv.contains_zero else "**"
    return f"{mark}{iv.mean:+.2f}{mark} [{iv.low:+.2f}, {iv.high:+.2f}]"


def agents_of(ids: np.ndarray) -> pd.DataFrame:
    """Each sample's agent and recording from its id alone (``<recording>/<agent>@<start>``, as data/rollout.py names
    samples): the ``vehicle`` and ``recording`` columns of a drivers file, for data without hidden drivers."""
    agents = [split_sample_id(i)[0] for i in ids]
    return pd.DataFrame({"vehicle": agents, "recording": [a.rpartition("/")[0] for a in agents]},
                        index=pd.Index(np.asarray(ids, dtype=str), name="source_id"))  # fmt: skip


def gain_rows(base_run: dict, head_runs: dict[str, dict]) -> list[tuple[str, pd.Series]]:
    """The baseline's final-step error per scenario and each head's gain over it (baseline minus head), by label;
    empty where the baseline has no per_scenario.npz."""
    base = final_step(Path(base_run["run_dir"]))
    if base is None:
        return []
    rows = [("baseline error", base)]
    for head in sorted(head_runs, key=figures.head_rank):
        run = final_step(Path(head_runs[head]["run_dir"]))
        if run is not None and run.index.equals(base.index):
            rows.append((f"{figures.label(head)} gain", base - run))
    return rows


def pairs_among(scenarios: pd.Index, pairs: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    """Which window pairs (and their control) lie wholly among these scenarios."""
    return np.logical_and.reduce([np.isin(w, scenarios) for w in pairs]) if len(pairs[0]) else np.zeros(0, bool)


def repeat_cells(values: pd.Series, pairs: tuple[np.ndarray, np.ndarray, np.ndarray]) -> list[Interval] | None:
    """rho of the values in an agent's two windows, in two agents' of one recording, and the difference (paired);
    None with fewer than three pairs among the values' scenarios."""
    seen = pairs_among(values.index, pairs)
    if seen.sum() < 3:
        return None
    one, same, two = (values[w[seen]].to_numpy() for w in pairs)
    return [rank_correlation_interval(one, same), rank_correlation_interval(one, two),
            rank_correlation_difference_interval(one, same, two)]  # fmt: skip


REPEAT_COLUMNS = ["ρ same driver, next window", "ρ another driver", "same minus another"]


def _caption(scenarios: int, pairs: int, traits: bool) -> str:
    over = f"over the {scenarios:,} validation scenarios (the last three columns over" if traits else "(over"
    return (f"Spearman's ρ {over} {pairs:,} agents with two windows: the value in an agent's next window, in another "
            "agent's of the same recording, and the difference, paired), 95 % bootstrap interval; bold: the interval "
            "excludes 0. A gain is the baseline's final-step minADE minus the head's (positive: the head is better)."
            + (" The traits are the target driver's vType, which the model never sees." if traits else ""))


def repeats_table(title: str, base_run: dict, head_runs: dict[str, dict]) -> str:
    """Does a head's gain repeat for the same agent in its next window, more than for another agent? From the
    sample ids alone (any data set: an agent is a recorded track)."""
    rows = gain_rows(base_run, head_runs)
    lines = [f"### {title}", "", "| per scenario | mean (m) | " + " | ".join(REPEAT_COLUMNS) + " |", "|---|---|---|---|---|"]
    if not rows:
        return "\n".join(lines[:2] + [f"(No per_scenario.npz in {base_run['run_dir']}.)", ""])
    pairs = window_pairs(agents_of(rows[0][1].index.to_numpy()))
    for what, values in rows:
        cells = repeat_cells(values, pairs)
        lines.append(f"| {what} | {values.mean():.3f} | " + " | ".join(map(_cell, cells) if cells else ["-"] * 3) + " |")
    return "\n".join(lines + ["", _caption(len(rows[0][1]), len(pairs[0]), traits=False), ""])


def drivers_table(title: str, recs: list[dict], drivers_path: Path, data_command: str) -> str:
    """Rows: per rung of the ladder (``predictor_epochs``), the baseline's error and each head's gain; columns: their
    rank correlation with each trait, and between one driver's two windows against two drivers' (95 % intervals)."""
    lines = [f"### {title}", ""]
    if not drivers_path.is_file():
        return "\n".join(lines + [f"(Not written: {drivers_path} is missing; `{data_command}` writes it.)", ""])
    drivers = read_drivers(drivers_path)
    pairs = window_pairs(drivers)
    columns = ["predictor epochs", "per scenario", "mean (m)", *(f"ρ {t}" for t in TRAITS.values()), *REPEAT_COLUMNS]
    lines += ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    runs_at: dict[int, dict[str, dict]] = defaultdict(dict)
    for r in recs:
        if r.get("predictor_epochs"):
            runs_at[int(r["predictor_epochs"])].setdefault(r["head"], r)
    scenarios = used = 0
    for epochs in sorted(runs_at):
        if "none" not in runs_at[epochs]:
            continue
        base_run = runs_at[epochs]["none"]
        rows = gain_rows(base_run, {h: r for h, r in runs_at[epochs].items() if h != "none"})
        if rows and len(unknown := rows[0][1].index.difference(drivers.index)):
            raise DriversFileError(f"{drivers_path} lacks {len(unknown)} scenarios of {base_run['run_dir']} "
                                   f"(e.g. {unknown[0]}); write it again with `{data_command}`")  # fmt: skip
        for what, values in rows:
            traits = drivers.loc[values.index]
            cells = [rank_correlation_interval(traits[t].to_numpy(), values.to_numpy()) for t in TRAITS]
            repeats = repeat_cells(values, pairs)
            shown = [*map(_cell, cells), *(map(_cell, repeats) if repeats else ["-"] * len(REPEAT_COLUMNS))]
            lines.append("| " + " | ".join([str(epochs), what, f"{values.mean():.3f}", *shown]) + " |")
            scenarios = len(values)
            used = int(pairs_among(values.index, pairs).sum())
    return "\n".join(lines + ["", _caption(scenarios, used, traits=True), ""])


def seed_agreement(base: list[dict], head_runs: dict[str, list[dict]]) -> str:
    """Per scenario, the baseline's final-step error and each head's gain over its own seed's baseline, rank
    correlated between each two training seeds (a note below a main table); '' with fewer than two seeds."""
    by_seed = {}
    for b in sorted(base, key=lambda r: r.get("seed", 0)):
        seed = b.get("seed", 0)
        rows = gain_rows(b, {h: r for h, runs in head_runs.items() for r in runs if r.get("seed", 0) == seed})
        if rows:
            by_seed[seed] = dict(rows)
    if len(by_seed) < 2:
        return ""
    parts = []
    for what in by_seed[min(by_seed)]:
        cells = []
        for one, two in combinations(sorted(by_seed), 2):
            if what in by_seed[one] and what in by_seed[two]:
                x, y = by_seed[one][what], by_seed[two][what]
                if not x.index.equals(y.index):
                    raise PairingError(f"seeds {one} and {two} of {what} were evaluated on different scenarios; "
                                       "compare runs on the same data and split")  # fmt: skip
                cells.append(f"seeds {one}-{two} {_cell(rank_correlation_interval(x.to_numpy(), y.to_numpy()))}")
        if cells:
            parts.append(f"{what} " + ", ".join(cells))
    return ("\nDoes a scenario's value repeat across training seeds? Spearman's ρ between seeds over the validation "
            "scenarios, 95 % bootstrap interval (bold: it excludes 0): " + "; ".join(parts) + ".")


def head_seed_agreement(base_run: dict, runs: dict[str, dict], others: dict[str, dict], seed: int) -> str:
    """Each head trained twice on the same frozen predictor (two head seeds): Spearman's rho of the two trainings'
    per-scenario gains over that predictor, beside ``seed_agreement``'s rho across training seeds: a gain that
    belongs to the predictor's own errors repeats here; one that is the head's training noise does not."""
    one, two = dict(gain_rows(base_run, runs)), dict(gain_rows(base_run, others))
    cells = []
    for what in (w for w in one if w != "baseline error" and w in two):
        rho = rank_correlation_interval(one[what].to_numpy(), two[what].to_numpy())
        shift = bootstrap_interval((one[what] - two[what]).to_numpy())  # the second training's minADE minus the first's
        cells.append(f"{what} {_cell(rho)}, {interval_text(shift)}")
    if not cells:
        return ""
    return ("\nDoes a scenario's gain repeat when the head is trained again on the same frozen predictor (another "
            f"head seed; training seed {seed})? Spearman's ρ between the two trainings' gains over the validation "
            "scenarios, 95 % bootstrap interval (bold: it excludes 0), then the second training's final-step minADE "
            "minus the first's (m, paired): " + "; ".join(cells) + ".")
