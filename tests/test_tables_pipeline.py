"""`python -m retrospect.tables profile=smoke` end to end: every job runs, every table and figure is written from the
published metrics.json files, a rerun skips everything on record (also on a new machine, where the run directories
are gone), and stage=collect works from the results folder alone."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import spearmanr

from commands import succeeded, succeeded_in_subprocess


def tables(tmp: Path, *args: str, own_process: bool = False) -> subprocess.CompletedProcess:
    """The smoke profile's command. A stage that runs jobs is a process of its own (it starts its forkserver of
    jobs); the others, a fork of the tests' job server (tests/commands.py), which saves a start-up (~15 s) each."""
    run = succeeded_in_subprocess if own_process else succeeded
    return run("retrospect.tables", "profile=smoke", f"out_dir={tmp / 'out'}", f"results_dir={tmp / 'results'}", *args)


@pytest.mark.slow
def test_smoke_profile_writes_every_table_and_figure(tmp_path, monkeypatch):
    monkeypatch.setenv("RETROSPECT_CACHE", str(tmp_path / "cache"))
    tables(tmp_path, own_process=True)
    results = tmp_path / "results"
    text = (results / "tables.md").read_text()
    runs = sorted(results.glob("*/*/metrics.json"))
    sweeps = {p.parent.parent.name for p in runs}
    assert sweeps == {"physics", "converge", "main", "blank", "budget", "blank_budget", "buffer", "head_seed", "ood"}
    for path in runs:  # every published run is in the tables with its own numbers
        rec = json.loads(path.read_text())
        assert f"{rec['minADE'][-1]:.3f}" in text, path
        assert (path.parent / "config.yaml").is_file()
        if rec["head"] != "none" or path.parent.parent.name != "physics":
            assert (path.parent / "per_scenario.npz").is_file(), path
    assert (results / "converge" / "seed=0" / "curve.csv").is_file()
    # the head trained again with another head seed on the same frozen predictor: paired with seed 0's baseline
    again, first = (json.loads((results / s / "head=ret_c,seed=0" / "metrics.json").read_text()) for s in ("head_seed", "main"))
    assert (again["seed"], again["head_seed"], "head_seed" in first) == (0, 1000, False)
    assert again["minADE"] != first["minADE"] and again["predictor_epochs"] == first["predictor_epochs"]
    assert "trained again on the same frozen predictor (another head seed; training seed 0)" in text
    for title in ("Physics references", "converged closed-loop baseline", "frozen predictor", "buffer hidden",
                  "training budget", "Buffer length", "Out-of-distribution"):  # fmt: skip
        assert title in text, title
    figures = {p.name: p.stat().st_size for p in (results / "figures").glob("*.png")}
    assert set(figures) == {"converge_curve.png", "main_per_step.png", "blank_per_step.png", "budget.png",
                            "blank_budget.png", "buffer.png", "head_seed_per_step.png", "ood_per_step.png"}  # fmt: skip
    assert min(figures.values()) > 5000

    # the budget sweep's hidden drivers (the data command, from the data its runs saw) and what the gain follows
    drivers = pd.read_csv(results / "budget" / "drivers.csv", index_col="source_id")
    with np.load(results / "budget" / "epochs=001,head=none,seed=0" / "per_scenario.npz") as rung:
        ids, final = rung["source_ids"], rung["minADE"][:, -1]
    assert set(ids) <= set(drivers.index) and drivers["speed_factor"].between(0.7, 1.3).all()
    rho = spearmanr(drivers.loc[ids, "speed_factor"], final).statistic
    row = next(ln for ln in text.split("### What the gain follows")[1].splitlines() if "| baseline error |" in ln)
    assert row.split(" | ")[3].strip("*").startswith(f"{rho:+.2f}"), row

    # a rerun finds every job on record and runs nothing
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "out").glob("*/*/metrics.json")}
    again = tables(tmp_path)
    assert sorted(re.findall(r"sweep (\w+), seed 0: on record", again.stdout + again.stderr)) == sorted(sweeps)
    assert stamps == {p: p.stat().st_mtime_ns for p in (tmp_path / "out").glob("*/*/metrics.json")}

    # a fresh clone has only the published results: collect rebuilds the same tables from them
    shutil.rmtree(tmp_path / "out")
    def status() -> list[str]:
        return [ln for ln in tables(tmp_path, "stage=status").stdout.splitlines() if ", seed " in ln]

    assert status() == [f"{s}, seed 0: on record" for s in ["physics", "converge", "main", "blank", "budget", "blank_budget",
                                                        "buffer", "head_seed", "ood"]]
    # one evaluation missing from the record: what it evaluates must run again, and what that was trained from
    shutil.move(results / "blank", tmp_path / "blank")
    lines = status()
    assert "physics, seed 0: on record" in lines and "budget, seed 0: on record" in lines
    assert "converge, seed 0: 0/1 done; to run: seed=0 (on record; again, for the runs that read it)" in lines
    assert "main, seed 0: waits for converge seed 0" in lines and "blank, seed 0: waits for main seed 0" in lines
    shutil.move(tmp_path / "blank", results / "blank")
    before = text
    tables(tmp_path, "stage=collect")
    assert (results / "tables.md").read_text().split("\n", 3)[3] == before.split("\n", 3)[3]
