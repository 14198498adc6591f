"""What the gain follows: SUMO's hidden drivers joined to the runs' per-scenario errors (tables/drivers.py), the rank
correlation with its bootstrap interval, the same-driver pairs and their control, and the data command's file."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from scipy.stats import spearmanr

from retrospect.data.__main__ import write_drivers
from retrospect.errors import DataSourceError
from retrospect.tables.collect import collect_tables
from retrospect.tables.drivers import DRIVERS_FILE, DriversFileError, drivers_arguments, window_pairs
from retrospect.tables.stats import (
    NonFiniteError,
    PairingError,
    rank_correlation_difference_interval,
    rank_correlation_interval,
)

SWEEPS = {"budget": {"train": [], "table": "budget", "drivers": ["data=sumo"], "title": "Budget"}}


def drivers_frame(vehicles: int = 100, recordings: int = 4, seed: int = 0) -> pd.DataFrame:
    """Two windows (@0, @46) of each vehicle; every vehicle its own driver, traits drawn at random."""
    rng = np.random.default_rng(seed)
    rows = []
    for v in range(vehicles):
        recording = f"sumo/val/{v % recordings:03d}"
        traits = {t: float(rng.uniform(0.5, 2.0)) for t in ("speed_factor", "tau", "accel", "decel", "sigma")}
        for start in (0, 46):
            rows.append({"source_id": f"{recording}/{v}@{start}", "recording": recording, "vehicle": f"{recording}/{v}",
                         "driver": f"driver{v:03d}", "car_follow_model": "IDM", **traits})  # fmt: skip
    return pd.DataFrame(rows).set_index("source_id")


def write_run(root: Path, name: str, head: str, ids: np.ndarray, final: np.ndarray, sweep: str = "budget",
              predictor_epochs: int | None = 1, seed: int = 0) -> Path:  # fmt: skip
    d = root / sweep / name
    d.mkdir(parents=True)
    errors = np.stack([final * 1.2, final * 1.1, final], -1).astype(np.float32)
    rec = {"dataset": "sumo", "head": head, "model": "LAformer", "K": 5, "B": 6, "R": 3, "split": "val", "seed": seed,
           "agent_dropout": 0.0, "minADE": errors.mean(0).tolist(), "minFDE": [1.0, 2.0, 3.0], "MR": [0.5, 0.4, 0.3],
           "metric_conventions": {"min_criterion": "ADE"}}  # fmt: skip
    if predictor_epochs:
        rec["predictor_epochs"] = predictor_epochs
    (d / "metrics.json").write_text(json.dumps(rec))
    np.savez(d / "per_scenario.npz", source_ids=ids, minADE=errors)
    return d


def test_rank_correlation_is_spearmans_with_a_bootstrap_interval():
    rng = np.random.default_rng(1)
    x = rng.normal(size=400)
    y = x + rng.normal(scale=2.0, size=400)
    iv = rank_correlation_interval(x, y)
    assert iv.mean == pytest.approx(spearmanr(x, y).statistic, abs=1e-12)
    assert iv.low < iv.mean < iv.high and iv.high - iv.low < 0.25 and not iv.contains_zero
    assert rank_correlation_interval(x, -x).mean == pytest.approx(-1.0)
    assert rank_correlation_interval(x, rng.normal(size=400)).contains_zero
    assert np.isnan(rank_correlation_interval(x, np.ones(400)).mean)  # a constant trait has no correlation
    z = rng.normal(size=400)
    both = rank_correlation_difference_interval(x, y, z)
    assert both.mean == pytest.approx(spearmanr(x, y).statistic - spearmanr(x, z).statistic, abs=1e-12)
    assert both.low < both.mean < both.high and not both.contains_zero
    with pytest.raises(PairingError, match="at least 3 pairs of equal length"):
        rank_correlation_interval(x, y[:-1])
    with pytest.raises(NonFiniteError, match="1 values of a rank correlation are not finite"):
        rank_correlation_interval(np.r_[x[:-1], np.nan], y)


def test_window_pairs_take_each_vehicles_first_two_windows_and_another_vehicle_of_its_recording_as_control():
    drivers = drivers_frame(vehicles=12, recordings=3)
    extra = drivers.loc["sumo/val/000/0@46"].copy()
    drivers.loc["sumo/val/000/0@92"] = extra  # a third window: not used
    drivers.loc["sumo/val/009/99@0"] = {**extra, "recording": "sumo/val/009", "vehicle": "sumo/val/009/99"}
    drivers.loc["sumo/val/009/99@46"] = {**extra, "recording": "sumo/val/009", "vehicle": "sumo/val/009/99"}
    first, again, other = window_pairs(drivers)
    assert len(first) == 12  # the vehicle alone in recording 009 has no control: left out
    vehicle = drivers["vehicle"]
    for a, b, c in zip(first, again, other, strict=True):
        assert a.endswith("@0") and b.endswith("@46") and vehicle[a] == vehicle[b]
        assert vehicle[c] != vehicle[a] and drivers.at[c, "recording"] == drivers.at[a, "recording"]
    assert sorted(other) == sorted(again)  # every second window is some other vehicle's control once


def test_the_gain_table_follows_a_trait_the_gain_is_made_of(tmp_path):
    drivers = drivers_frame()
    ids = drivers.index.to_numpy(dtype=str)
    base = np.random.default_rng(2).gamma(4.0, 0.5, size=len(ids)) + 1.0
    gain = drivers["speed_factor"].to_numpy() * 0.3  # the head corrects exactly the driver's speed factor
    write_run(tmp_path, "epochs=001,head=none,seed=0", "none", ids, base)
    write_run(tmp_path, "epochs=001,head=ret_c,seed=0", "ret_c", ids, base - gain)

    text = collect_tables(tmp_path, SWEEPS).read_text()  # no drivers file yet: the table says how to write it
    assert f"(Not written: {tmp_path / 'budget' / DRIVERS_FILE} is missing; `python -m retrospect.data data=sumo" in text

    drivers.to_csv(tmp_path / "budget" / DRIVERS_FILE)
    text = collect_tables(tmp_path, SWEEPS).read_text()
    section = text.split("### What the gain follows")[1]
    rows = {line.split(" | ")[1]: line.split(" | ") for line in section.splitlines() if line.startswith("| 1 | ")}
    assert set(rows) == {"baseline error", "Ret-C gain"}
    ret_c = rows["Ret-C gain"]
    assert ret_c[2] == f"{gain.mean():.3f}"
    assert ret_c[3] == "**+1.00** [+1.00, +1.00]"  # rho with the speed factor
    assert ret_c[8] == "**+1.00** [+1.00, +1.00]"  # the same driver's next window: the same gain
    other = float(ret_c[9].strip(" |*").split()[0])
    assert abs(other) < 0.3  # another driver's: unrelated
    excess = ret_c[10].strip(" |")
    assert excess.startswith(f"**{1.0 - other:+.2f}**")  # the same driver's minus another's, its interval clear of 0
    rho = spearmanr(drivers["tau"], base).statistic
    assert rows["baseline error"][4].strip("*").startswith(f"{rho:+.2f}")
    assert "over the 200 validation scenarios (the last three columns over 100 agents with two windows" in text

    drivers.drop(index=ids[5]).to_csv(tmp_path / "budget" / DRIVERS_FILE)
    with pytest.raises(DriversFileError, match=r"lacks 1 scenarios of .*epochs=001,head=none,seed=0 \(e.g. sumo/val/"):
        collect_tables(tmp_path, SWEEPS)
    drivers.drop(columns="tau").to_csv(tmp_path / "budget" / DRIVERS_FILE)
    with pytest.raises(DriversFileError, match=r"lacks the columns \['tau'\]"):
        collect_tables(tmp_path, SWEEPS)


def test_the_data_command_writes_one_row_per_validation_sample_and_refuses_what_it_cannot(tmp_path):
    agents = drivers_frame(vehicles=4, recordings=2)
    agents = agents[~agents.index.str.endswith("@46")].rename(index=lambda i: i.rsplit("@", 1)[0])
    ids = [f"{a}@{s}" for a in agents.index for s in (0, 46)]
    asked = []

    def hidden_drivers(split, seed):
        asked.append((split, seed))
        return agents

    dm = SimpleNamespace(name="sumo", seed=3, source=SimpleNamespace(hidden_drivers=hidden_drivers),
                         dataset=lambda split: SimpleNamespace(store=SimpleNamespace(source_ids=ids)))  # fmt: skip
    path = write_drivers(dm, tmp_path / "out" / DRIVERS_FILE)
    table = pd.read_csv(path, index_col="source_id")
    assert asked == [("val", 3)] and list(table.index) == ids
    assert table.loc[ids[1], "speed_factor"] == pytest.approx(agents.iloc[0]["speed_factor"], abs=1e-4)

    dm.dataset = lambda split: SimpleNamespace(store=SimpleNamespace(source_ids=[*ids, "sumo/val/000/77@0"]))
    with pytest.raises(DataSourceError, match=r"1 validation targets \(e.g. sumo/val/000/77\) are not in its networks"):
        write_drivers(dm, tmp_path / "again.csv")
    with pytest.raises(DataSourceError, match="its source has no hidden drivers"):
        write_drivers(SimpleNamespace(name="interaction", source=object()), tmp_path / "x.csv")


def test_the_drivers_file_is_written_from_the_data_the_runs_saw():
    common = ["data.source.val_networks=1", "logger=csv", "data.limit_val=24"]
    assert drivers_arguments(["data=sumo"], common, Path("r/drivers.csv")) == [
        "data.source.val_networks=1", "data.limit_val=24", "data=sumo", "drivers=r/drivers.csv"]


def test_a_main_table_with_repeats_asks_whether_an_agents_gain_comes_again_in_its_next_window(tmp_path):
    agents = drivers_frame()  # only the sample ids are used: <recording>/<agent>@<start>
    ids = agents.index.to_numpy(dtype=str)
    rng = np.random.default_rng(4)
    base = rng.gamma(4.0, 0.5, size=len(ids)) + 1.0
    per_agent = {v: rng.uniform(0.0, 0.5) for v in agents["vehicle"].unique()}
    gain = agents["vehicle"].map(per_agent).to_numpy()  # the same gain in both of an agent's windows
    write_run(tmp_path, "seed=0", "none", ids, base, sweep="converge_x", predictor_epochs=None)
    write_run(tmp_path, "head=ret_c,seed=0", "ret_c", ids, base - gain, sweep="x", predictor_epochs=None)
    sweeps = {"converge_x": {"train": [], "table": "curve"},
              "x": {"train": [], "of": "converge_x", "baseline_from": "converge_x", "repeats": True, "title": "X"}}
    text = collect_tables(tmp_path, sweeps).read_text()
    section = text.split("### Does the gain repeat for the same agent?")[1]
    assert section.startswith(" Its next window against another agent's (x, seed 0)")
    row = next(line for line in section.splitlines() if line.startswith("| Ret-C gain |")).split(" | ")
    assert row[1] == f"{gain.mean():.3f}" and row[2] == "**+1.00** [+1.00, +1.00]"
    assert abs(float(row[3].strip("*").split()[0])) < 0.3 and row[4].startswith("**")
    assert "over 100 agents with two windows" in section


def test_a_main_table_with_seeds_says_whether_each_scenarios_error_and_gain_repeat_across_seeds(tmp_path):
    ids = np.array([f"sumo/val/000/{v}@0" for v in range(300)])
    rng = np.random.default_rng(5)
    hard, helped = rng.gamma(4.0, 0.5, len(ids)), rng.uniform(0.0, 0.3, len(ids))  # per scenario, in every seed
    for seed in (0, 1):
        base = hard + rng.normal(0, 0.01, len(ids))
        write_run(tmp_path, f"seed={seed}", "none", ids, base, sweep="converge", predictor_epochs=None, seed=seed)
        write_run(tmp_path, f"head=ret_c,seed={seed}", "ret_c", ids, base - helped, sweep="main", seed=seed)
        own = rng.uniform(0.0, 0.3, len(ids))  # Ret-S: a gain of this seed's own
        write_run(tmp_path, f"head=ret_s,seed={seed}", "ret_s", ids, base - own, sweep="main", seed=seed)
    sweeps = {"converge": {"train": [], "table": "curve", "title": "Converged"},
              "main": {"train": [], "baseline_from": "converge", "title": "Main"}}  # fmt: skip
    main = collect_tables(tmp_path, sweeps).read_text().split("### Main")[1]
    note = next(line for line in main.splitlines() if line.startswith("Does a scenario's value repeat"))
    cells = dict(part.split(" seeds 0-1 ") for part in note.split("excludes 0): ", 1)[1].rstrip(".").split("; "))
    assert set(cells) == {"baseline error", "Ret-S gain", "Ret-C gain"}
    assert cells["baseline error"].startswith("**+1.00**") and cells["Ret-C gain"].startswith("**+1.00**")
    low, high = (float(v) for v in cells["Ret-S gain"].split("[")[1].rstrip("]").split(", "))
    assert low < 0 < high and not cells["Ret-S gain"].startswith("**")


def test_a_head_trained_again_on_the_same_predictor_says_whether_its_gain_repeats(tmp_path):
    # Ret-C corrects the predictor's own errors (the same gain in both trainings); Ret-S's gain is its training's noise
    ids = np.array([f"sumo/val/000/{v}@0" for v in range(300)])
    rng = np.random.default_rng(6)
    base, fixed = rng.gamma(4.0, 0.5, len(ids)), rng.uniform(0.0, 0.3, len(ids))
    write_run(tmp_path, "seed=2", "none", ids, base, sweep="converge", predictor_epochs=None, seed=2)
    write_run(tmp_path, "seed=0", "none", ids, base * 2, sweep="converge", predictor_epochs=None, seed=0)
    for sweep in ("main", "head_seed"):
        write_run(tmp_path, "head=ret_c,seed=2", "ret_c", ids, base - fixed, sweep=sweep, seed=2)
        write_run(tmp_path, "head=ret_s,seed=2", "ret_s", ids, base - rng.uniform(0.0, 0.3, len(ids)), sweep=sweep, seed=2)
    sweeps = {"converge": {"train": [], "table": "curve", "title": "Converged"},
              "main": {"train": [], "baseline_from": "converge", "title": "Main"},
              "head_seed": {"train": [], "baseline_from": "converge", "same_predictor": "main", "title": "Again"}}  # fmt: skip
    again = collect_tables(tmp_path, sweeps).read_text().split("### Again")[1]
    note = next(line for line in again.splitlines() if line.startswith("Does a scenario's gain repeat when the head"))
    assert "(another head seed; training seed 2)" in note
    assert "| baseline (no retrospection) | 5 | - | 1 |" in again  # its own seed's baseline row, not all the baselines
    cells = dict(part.split(" gain ") for part in note.split("(m, paired): ", 1)[1].rstrip(".").split("; "))
    assert set(cells) == {"Ret-S", "Ret-C"}
    assert cells["Ret-C"] == "**+1.00** [+1.00, +1.00], +0.000 [+0.000, +0.000] (contains 0)"  # the same gain twice
    low, high = (float(v) for v in cells["Ret-S"].split("[")[1].split("]")[0].split(", "))
    assert low < 0 < high and not cells["Ret-S"].startswith("**")
