"""Tables from published metrics.json files: the plan of jobs, seeds and intervals, every table kind."""

from __future__ import annotations

import json
import re
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from retrospect.tables.collect import collect_tables
from retrospect.tables.plan import Job, PlanError, Runs, expand_grid, plan_sweep, run_again
from retrospect.tables.stats import (
    NonFiniteError,
    PairingError,
    bootstrap_interval,
    change_of_differences,
    mean_std,
    paired_differences,
)

IDS = np.array([f"sumo/val/{i:03d}" for i in range(200)])


def write_run(root, experiment, name, head, ade, b=6, seed=0, model="LAformer", per_scenario=None, **extra):
    d = root / experiment / name
    d.mkdir(parents=True)
    rec = {"dataset": "sumo", "head": head, "model": model, "K": 5, "B": b, "R": 3, "split": "val", "seed": seed,
           "agent_dropout": 0.0, "minADE": ade, "minFDE": [2 * a for a in ade], "MR": [0.5, 0.4, 0.3],
           "metric_conventions": {"min_criterion": "ADE"}, **extra}  # fmt: skip
    (d / "metrics.json").write_text(json.dumps(rec))
    if per_scenario is not None:
        np.savez(d / "per_scenario.npz", source_ids=IDS, minADE=per_scenario.astype(np.float32))
    return d


def scenario_errors(final: float, seed: int, noise: float = 0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = rng.gamma(4.0, final / 4.0, size=len(IDS))
    return np.stack([base * 1.1, base * 1.05, base], -1) + rng.normal(0, noise * 0.01, (len(IDS), 3))


def test_grid_expansion_and_job_names(tmp_path):
    assert expand_grid(["experiment=x", "head=ret_s,ret_c", "B=1,2"]) == [
        ["experiment=x", "head=ret_s", "B=1"], ["experiment=x", "head=ret_s", "B=2"],
        ["experiment=x", "head=ret_c", "B=1"], ["experiment=x", "head=ret_c", "B=2"]]  # fmt: skip
    assert expand_grid(["data.source.network_size=[3,3]"]) == [["data.source.network_size=[3,3]"]]
    jobs = plan_sweep("main", {"train": ["experiment=x", "head=ret_s,ret_c"], "seeds": "all"}, [0, 1], ["c=1"],
                      ["trainer.max_epochs=2"], Runs(tmp_path))  # fmt: skip
    assert [j.name for j in jobs] == ["head=ret_s,seed=0", "head=ret_s,seed=1", "head=ret_c,seed=0", "head=ret_c,seed=1"]
    assert jobs[1].overrides == ["experiment=x", "head=ret_s", "seed=1", "c=1", "trainer.max_epochs=2"]
    with pytest.raises(PlanError, match="exactly one of train/eval"):
        plan_sweep("bad", {"train": [], "eval": []}, [0], [], [], Runs(tmp_path))
    with pytest.raises(PlanError, match=re.escape("bootstrap must be one of ['scenario', 'track'], got 'tracks'")):
        plan_sweep("bad", {"train": [], "bootstrap": "tracks"}, [0], [], [], Runs(tmp_path))


def test_two_stage_sweeps_take_the_same_seeds_baseline_and_its_ladder(tmp_path):
    with pytest.raises(PlanError, match="head=none run with seed=0"):
        plan_sweep("main", {"train": ["head=ret_c"], "of": "converge"}, [0], [], [], Runs(tmp_path))
    for seed in (0, 1):
        d = write_run(tmp_path, "converge", f"seed={seed}", "none", [1, 1, 1], seed=seed,
                      checkpoint=f"/moved/epoch{seed}.ckpt")  # fmt: skip
        (d / "checkpoints" / "ladder").mkdir(parents=True)
        (d / "checkpoints" / f"epoch{seed}.ckpt").write_bytes(b"x")  # found beside its metrics.json after a move
        for e in range(3):
            (d / "checkpoints" / "ladder" / f"epoch{e:03d}.ckpt").write_bytes(b"x")
    jobs = plan_sweep("main", {"train": ["head=ret_c"], "of": "converge", "seeds": "all"}, [0, 1], [], [], Runs(tmp_path))
    assert [j.name for j in jobs] == ["head=ret_c,seed=0", "head=ret_c,seed=1"]
    assert f"system.predictor_checkpoint='{tmp_path}/converge/seed=1/checkpoints/epoch1.ckpt'" in jobs[1].overrides
    rungs = plan_sweep("budget", {"train": ["head=ret_s,ret_c"], "of": "converge", "rungs": [1, 2, 8]}, [0, 1], [],
                       [], Runs(tmp_path))  # fmt: skip
    # rung 8 is beyond the ladder (the baseline stopped earlier): skipped; one baseline evaluation per rung; rung by
    # rung, so a session that ends early leaves the first rungs whole
    assert [(j.kind, j.name) for j in rungs] == [
        ("eval", "epochs=001,head=none,seed=0"), ("train", "epochs=001,head=ret_s,seed=0"),
        ("train", "epochs=001,head=ret_c,seed=0"), ("eval", "epochs=002,head=none,seed=0"),
        ("train", "epochs=002,head=ret_s,seed=0"), ("train", "epochs=002,head=ret_c,seed=0")]  # fmt: skip
    assert any(o.endswith("ladder/epoch001.ckpt'") for o in rungs[4].overrides)
    assert {j.source for j in rungs} == {"converge/seed=0"}
    evals = plan_sweep("ood", {"eval": ["eval=ood"], "of": ["converge"]}, [0, 1], [], [], Runs(tmp_path))
    assert [j.name for j in evals] == ["seed=0", "seed=1"] and "seed=1" in evals[1].overrides
    # the scheduler plans seed by seed: an evaluation unit takes the source runs of its seed only
    seed1 = plan_sweep("ood", {"eval": ["eval=ood"], "of": ["converge"]}, [1], [], [], Runs(tmp_path))
    assert [j.name for j in seed1] == ["seed=1"]


def test_a_sweep_can_start_from_a_rung_of_a_baseline_still_training(tmp_path):
    ladder = tmp_path / "converge" / "seed=0" / "checkpoints" / "ladder"
    ladder.mkdir(parents=True)  # no metrics.json: the baseline is still training
    (ladder / "epoch008.ckpt").write_bytes(b"x")
    spec = {"train": ["experiment=w", "head=none,ret_c"], "of": "converge", "from_epoch": 9}
    jobs = plan_sweep("warm", spec, [0], [], ["trainer.max_epochs=2"], Runs(tmp_path))
    assert [j.name for j in jobs] == ["head=none,seed=0", "head=ret_c,seed=0"]  # no rung evaluation: both train
    assert jobs[0].overrides[-1] == f"system.predictor_checkpoint='{ladder / 'epoch008.ckpt'}'"
    with pytest.raises(PlanError, match="no checkpoint after 12 epochs"):
        plan_sweep("warm", {**spec, "from_epoch": 12}, [0], [], [], Runs(tmp_path))
    with pytest.raises(PlanError, match="head=none run with seed=1"):
        plan_sweep("warm", spec, [1], [], [], Runs(tmp_path))


def test_the_published_record_names_a_sweeps_jobs_without_the_run_directories(tmp_path):
    # a new machine: the runs are gone, their published files (metrics.json, curve.csv; no checkpoints) are tracked
    record = tmp_path / "results"
    d = write_run(record, "converge", "seed=0", "none", [1, 1, 1], checkpoint="/gone/epoch9.ckpt")
    (d / "curve.csv").write_text("epoch,val/minADE\n" + "".join(f"{e},1.0\n" for e in range(3)))
    budget = {"train": ["head=ret_c"], "of": "converge", "rungs": [1, 2, 8]}
    names = [j.name for j in plan_sweep("budget", budget, [0], [], [], Runs(record, published=True))]
    assert names == ["epochs=001,head=none,seed=0", "epochs=001,head=ret_c,seed=0",
                     "epochs=002,head=none,seed=0", "epochs=002,head=ret_c,seed=0"]  # fmt: skip
    main = plan_sweep("main", {"train": ["head=ret_c"], "of": "converge"}, [0], [], [], Runs(record, published=True))
    assert [j.name for j in main] == ["head=ret_c,seed=0"]
    with pytest.raises(PlanError, match=r"checkpoint /gone/epoch9.ckpt of .* is gone"):  # to run, it needs the checkpoint
        plan_sweep("main", {"train": ["head=ret_c"], "of": "converge"}, [0], [], [], Runs(record))


def test_a_run_made_again_with_other_numbers_replaces_its_record_and_its_readers_turn_stale(tmp_path, caplog):
    from retrospect.tables.record import on_record, stale_records
    from retrospect.tables.runner import publish

    out, results = tmp_path / "out", tmp_path / "results"
    run = write_run(out, "main", "head=ret_c,seed=0", "ret_c", [1.0, 0.9, 0.8])
    publish(run, out, results)
    reader = Job("eval", "ood", "head=ret_c,seed=0", source="main/head=ret_c,seed=0")
    publish(write_run(out, "ood", reader.name, "ret_c", [1.1, 1.0, 0.9]), out, results, source=reader.source)
    record = results / "main" / "head=ret_c,seed=0" / "metrics.json"
    with caplog.at_level("WARNING", logger="retrospect.tables"):
        publish(run, out, results, keep_record=True)  # made again for its checkpoints, the same numbers: kept
    assert not caplog.text and on_record(reader, results)
    (run / "metrics.json").write_text((run / "metrics.json").read_text().replace("0.8", "0.7"))
    with caplog.at_level("WARNING", logger="retrospect.tables"):
        publish(run, out, results, keep_record=True)  # other numbers: its readers read these checkpoints now
    assert ("reran with other numbers than its record: minADE [1.0, 0.9, 0.7], was [1.0, 0.9, 0.8]; the record is "
            "replaced and the records that read it are made anew") in caplog.text
    assert json.loads(record.read_text())["minADE"][-1] == 0.7
    assert not on_record(reader, results)  # its OOD evaluation read the run that is no longer on record
    assert stale_records(results) == ["ood/head=ret_c,seed=0"]
    assert "**Stale**: `ood/head=ret_c,seed=0` read an earlier run" in collect_tables(results).read_text()


def test_a_record_made_from_an_earlier_run_of_its_source_is_stale(tmp_path):
    from retrospect.tables.record import on_record
    from retrospect.tables.runner import publish

    results, machines = tmp_path / "results", iter(range(10))

    def made(sweep: str, name: str, head: str, ade: list[float], source: str = "") -> None:
        out = tmp_path / f"machine{next(machines)}"  # each run on a machine of its own, published to one record
        publish(write_run(out, sweep, name, head, ade), out, results, source=source)

    warm = Job("train", "memory_warm", "head=ret_c,seed=0", source="converge/seed=0")
    made("converge", "seed=0", "none", [1.0, 0.9])
    made("memory_warm", warm.name, "ret_c", [0.8, 0.7], warm.source)
    assert on_record(warm, results)
    # the baseline is trained anew under the same name: the warm start's record read the earlier one
    made("converge", "seed=0", "none", [1.0, 0.85])
    assert not on_record(warm, results)
    made("memory_warm", warm.name, "ret_c", [0.8, 0.65], warm.source)
    assert on_record(warm, results)
    # a record published before sources were written down cannot tell: it stays
    (results / "memory_warm" / warm.name / "source.json").unlink()
    made("converge", "seed=0", "none", [1.0, 0.8])
    assert on_record(warm, results) and not on_record(Job("train", "main", "head=ret_c,seed=0"), results)
    # ... until it is made again for its checkpoints: the same numbers came from the source on record now
    out = tmp_path / "machine_again"
    publish(write_run(out, "memory_warm", warm.name, "ret_c", [0.8, 0.65]), out, results, keep_record=True, source=warm.source)
    assert on_record(warm, results)
    made("converge", "seed=0", "none", [1.0, 0.75])
    assert not on_record(warm, results)


def test_a_training_on_record_runs_again_only_to_its_best_epoch(tmp_path):
    write_run(tmp_path, "converge", "seed=0", "none", [1, 1, 1], checkpoint="/gone/converge/seed=0/checkpoints/epoch013.ckpt")
    job = run_again(Job("train", "converge", "seed=0", ["experiment=sumo_converge", "seed=0"], threads=2), tmp_path)
    assert job.overrides == ["experiment=sumo_converge", "seed=0", "trainer.max_epochs=14"] and job.again and job.threads == 2
    evaluation = run_again(Job("eval", "ood", "seed=0", ["eval=ood"]), tmp_path)
    assert evaluation.overrides == ["eval=ood"] and evaluation.again
    # its readers need only the first 4 epochs of its ladder: it stops there, partial (not the record's numbers)
    early = run_again(Job("train", "converge", "seed=0", ["seed=0"]), tmp_path, epochs=4)
    assert early.overrides == ["seed=0", "trainer.max_epochs=4"] and early.partial == 4
    late = run_again(Job("train", "converge", "seed=0", ["seed=0"]), tmp_path, epochs=20)
    assert late.overrides == ["seed=0", "trainer.max_epochs=14"] and not late.partial


def test_a_training_made_again_partly_is_left_unfinished_for_later_readers(tmp_path, monkeypatch):
    from retrospect.tables import runner

    def train(cmd, cwd, env, stdout, stderr):  # stands in for retrospect.train: a finished run writes metrics.json
        run_dir = Path(cmd[-1].partition("=")[2].strip("'"))
        (run_dir / "metrics.json").write_text("{}")
        (run_dir / "checkpoints" / "ladder").mkdir(parents=True)
        for e in range(2):
            (run_dir / "checkpoints" / "ladder" / f"epoch{e:03d}.ckpt").write_bytes(b"x")
        return subprocess.CompletedProcess(cmd, 0)

    monkeypatch.setattr(runner.subprocess, "run", train)
    job = Job("train", "converge", "seed=0", ["trainer.max_epochs=2"], again=True, partial=2)
    run_dir = runner.run_job(job, tmp_path)
    assert (run_dir / runner.PARTIAL_METRICS).is_file() and not (run_dir / "metrics.json").is_file()
    # as far as its readers need it is done, also for readers of fewer epochs; one that needs more resumes it
    assert job.finished(tmp_path) and replace(job, partial=1).finished(tmp_path)
    assert not replace(job, partial=4).finished(tmp_path) and not replace(job, partial=0).finished(tmp_path)
    # the rungs it has trained are planned from it; a later one is left to the run that trains that far
    jobs = plan_sweep("budget", {"train": ["head=ret_c"], "of": "converge", "rungs": [1, 2, 4]}, [0], [], [], Runs(tmp_path))
    assert [(j.name, j.reads_epochs) for j in jobs] == [
        ("epochs=001,head=none,seed=0", 1), ("epochs=001,head=ret_c,seed=0", 1),
        ("epochs=002,head=none,seed=0", 2), ("epochs=002,head=ret_c,seed=0", 2)]  # fmt: skip


def test_a_training_budget_may_not_change_the_validation_set(tmp_path):
    # evaluations of a sweep's checkpoints get only the common overrides: a validation limit in a budget would
    # pair runs over different scenarios (found in the quick profile's Argoverse-like sweeps)
    with pytest.raises(PlanError, match="set it in the profile's common"):
        plan_sweep("converge_av", {"train": ["experiment=sumo_av_converge"]}, [0], [], ["data.limit_val=200"], Runs(tmp_path))


def test_finished_jobs_are_skipped_and_train_jobs_resume(tmp_path, monkeypatch):
    from retrospect.tables import runner

    calls, envs = [], []

    def run(cmd, env, **kw):
        calls.append(cmd), envs.append({"OMP_NUM_THREADS": env["OMP_NUM_THREADS"]})
        return type("P", (), {"returncode": 0})

    monkeypatch.setattr(runner.subprocess, "run", run)
    done = Job("train", "main", "head=ret_c,seed=0", ["head=ret_c"])
    write_run(tmp_path, "main", done.name, "ret_c", [1, 1, 1])
    todo = Job("train", "main", "head=ret_s,seed=0", ["head=ret_s"])
    for job in (done, todo):
        runner.run_job(job, tmp_path)
    (cmd,) = calls
    assert "head=ret_s" in cmd and "resume=true" in cmd and f"hydra.run.dir='{tmp_path}/main/head=ret_s,seed=0'" in cmd
    assert envs == [{"OMP_NUM_THREADS": "1"}]  # the job's threads, whatever the machine has (the numbers depend on it)
    jobs = plan_sweep("converge", {"train": ["experiment=x"], "threads": 2}, [0], [], [], Runs(tmp_path))
    assert [j.threads for j in jobs] == [2]


def test_bootstrap_interval_and_pairing(tmp_path):
    m, s, n = mean_std([1.0, 1.2, 1.4])
    assert (m, n) == (pytest.approx(1.2), 3) and s == pytest.approx(0.2)
    rng = np.random.default_rng(0)
    iv = bootstrap_interval(rng.normal(-0.1, 0.2, 2000))
    assert iv.low < -0.1 < iv.high and not iv.contains_zero and iv.high - iv.low < 0.05
    assert bootstrap_interval(rng.normal(0.0, 0.2, 2000)).contains_zero
    a = write_run(tmp_path, "x", "a", "ret_c", [1, 1, 1], per_scenario=scenario_errors(1.0, 0))
    b = write_run(tmp_path, "x", "b", "none", [1, 1, 1], per_scenario=scenario_errors(1.0, 0) + 0.5)
    assert paired_differences([(a, b)]) == pytest.approx(np.full(len(IDS), -0.5), abs=1e-5)
    np.savez(b / "per_scenario.npz", source_ids=IDS[::-1], minADE=scenario_errors(1.0, 0).astype(np.float32))
    with pytest.raises(PairingError, match="different scenarios"):
        paired_differences([(a, b)])
    # a shifted pair and a reference pair, each paired in itself, on different scenarios from each other
    c = write_run(tmp_path, "x", "c", "none", [1, 1, 1], per_scenario=scenario_errors(1.0, 0))
    np.savez(c / "per_scenario.npz", source_ids=IDS[::-1], minADE=scenario_errors(1.0, 0).astype(np.float32))
    assert change_of_differences([(a, a)], [(a, a)]) == pytest.approx(np.zeros(len(IDS)))
    with pytest.raises(PairingError, match="different scenarios"):
        change_of_differences([(a, a)], [(c, b)])
    # a NaN in a run's per-scenario errors is a broken evaluation: named, not dropped from the interval
    broken = scenario_errors(1.0, 0)
    broken[[3, 7], -1] = np.nan
    np.savez(b / "per_scenario.npz", source_ids=IDS, minADE=broken.astype(np.float32))
    with pytest.raises(NonFiniteError, match=r"b/per_scenario.npz: minADE of 2 of 200 scenarios is not finite"):
        paired_differences([(a, b)])
    with pytest.raises(NonFiniteError, match="1 of 2 paired differences"):
        bootstrap_interval(np.array([0.1, np.inf]))


def test_a_track_bootstrap_resamples_whole_tracks_of_overlapping_windows(tmp_path):
    """20 tracks of 10 identical windows: resampled by window the interval is ~sqrt(10) too narrow; by track it is
    exactly the bootstrap of the 20 track means (equal sizes: the same draws)."""
    per_track = np.random.default_rng(1).normal(-0.1, 0.2, 20)
    diff, tracks = np.repeat(per_track, 10), np.repeat([f"scene/{t:02d}" for t in range(20)], 10)
    by_track = bootstrap_interval(diff, clusters=tracks)
    same = bootstrap_interval(per_track)
    assert (by_track.mean, by_track.low, by_track.high) == pytest.approx((same.mean, same.low, same.high), abs=1e-12)
    by_window = bootstrap_interval(diff)
    assert 2.5 < (by_track.high - by_track.low) / (by_window.high - by_window.low) < 4.5
    # the sweep key: its table's interval and caption
    ids = np.array([f"sumo/val/{t:03d}@{w}" for t in range(20) for w in range(10)])
    errors = np.stack([np.full(200, 1.0)] * 3, -1)
    for name, head, err in (("base", "none", errors), ("head=ret_c,seed=0", "ret_c", errors + diff[:, None])):
        d = tmp_path / ("physics" if head == "none" else "retro") / name
        d.mkdir(parents=True)
        (d / "metrics.json").write_text(json.dumps({
            "dataset": "sumo", "head": head, "model": "Fan", "K": 5, "B": 6, "R": 3, "split": "val", "seed": 0,
            "agent_dropout": 0.0, "minADE": err.mean(0).tolist(), "minFDE": [2, 2, 2], "MR": [0.5] * 3}))  # fmt: skip
        np.savez(d / "per_scenario.npz", source_ids=ids, minADE=err.astype(np.float32))
    retro = {"train": [], "baseline_from": "physics", "title": "Retro", "bootstrap": "track"}
    text = collect_tables(tmp_path, {"physics": SWEEPS["physics"], "retro": retro}).read_text().split("### Retro")[1]
    assert f"[{by_track.low:+.3f}, {by_track.high:+.3f}]" in text
    assert "2,000 resamples of the validation tracks, all windows of a track together" in text


def test_compare_prints_each_runs_paired_difference_to_a_baseline_and_names_a_missing_run(tmp_path, capsys):
    from retrospect.tables.compare import main

    errors = scenario_errors(1.0, 0)
    base = write_run(tmp_path, "diag", "in_distribution", "none", errors.mean(0).tolist(), per_scenario=errors)
    missed = {"rollouts": 200, "rollouts_missing_agents": 150, "agents": 3000, "agents_missed": 300}
    ood = write_run(tmp_path, "diag", "ood", "none", (errors.mean(0) + 0.2).tolist(), per_scenario=errors + 0.2,
                    agents_missed=missed)  # fmt: skip
    same = write_run(tmp_path, "diag", "same", "none", errors.mean(0).tolist(), per_scenario=errors)
    assert main([str(base), str(ood), str(same)]) == 0
    lines = capsys.readouterr().out.splitlines()
    final = errors[:, -1].mean()
    assert lines[0].endswith(f"final-step minADE {final:.3f} m (baseline)")
    assert f"{100 * 0.2 / final:+.1f} %" in lines[1] and "+0.200 [+0.200, +0.200]" in lines[1]
    assert "300 of 3,000 non-target agents missed (10.0 %), in 150 of 200 rollouts" in lines[1]
    assert "+0.000 [+0.000, +0.000] (contains 0)" in lines[2]
    assert main([str(base), str(tmp_path / "gone")]) == 1
    assert capsys.readouterr().err.startswith(f"CompareError: {tmp_path / 'gone'}/metrics.json not found")


def zero_mean_noise(shape, seed):
    noise = np.random.default_rng(100 + seed).normal(0, 0.05, shape)
    return noise - noise.mean(0)


SWEEPS = {
    "physics": {"eval": [], "table": "physics", "title": "Physics"},
    "converge": {"train": [], "table": "curve", "title": "Converged baseline"},
    "main": {"train": [], "of": "converge", "baseline_from": "converge", "title": "Main"},
    "budget": {"train": [], "table": "budget", "baseline_from": ["converge", "main"], "title": "Budget"},
    "buffer": {"train": [], "table": "buffer", "baseline_from": ["main", "converge"], "title": "Buffer"},
    "ood": {"eval": [], "reference": ["converge", "main"], "title": "OOD"},
}


def test_a_head_on_a_physics_predictor_is_compared_with_it_and_its_row_comes_once(tmp_path):
    fan = scenario_errors(2.7, 0)
    write_run(tmp_path, "physics", "model=physics_fan,K=5,seed=0", "none", fan.mean(0).tolist(), model="PhysicsFan",
              per_scenario=fan)  # fmt: skip
    write_run(tmp_path, "physics_retro", "head=ret_c,seed=0", "ret_c", (fan * 0.6).mean(0).tolist(), model="PhysicsFan",
              per_scenario=fan * 0.6)  # fmt: skip
    sweeps = {"physics": SWEEPS["physics"], "physics_retro": {"train": [], "baseline_from": "physics", "title": "On physics"}}
    table = collect_tables(tmp_path, sweeps).read_text().split("### On physics")[1]
    rows = [line for line in table.splitlines() if line.startswith("| ")][1:]  # below the header
    assert [r.split(" | ")[0] for r in rows] == ["| physics: physics_fan (K=5)", "| Ret-C"]
    assert "| 1 |" in rows[0] and "-40.0 %" in rows[1]


def test_physics_references_of_one_class_and_k_are_rows_of_their_own(tmp_path):
    """Constant velocity, the devkit's ConstantVelocityHeading and PhysicsOracle are one class with K=1: each is its
    own row by its config, never one row with two "seeds"."""
    for name, final in (("constant_velocity", 4.8), ("constant_velocity_heading", 5.0), ("physics_oracle", 3.1)):
        write_run(tmp_path, "physics", f"model={name},K=1,seed=0", "none", [final - 0.2, final - 0.1, final],
                  model="PhysicsPredictor", K=1)  # fmt: skip
    table = collect_tables(tmp_path, {"physics": SWEEPS["physics"]}).read_text()
    rows = [line for line in table.splitlines() if line.startswith("| physics:")]
    assert [r.split(" | ")[0] for r in rows] == ["| physics: constant_velocity (K=1)",
                                                 "| physics: constant_velocity_heading (K=1)",
                                                 "| physics: physics_oracle (K=1)"]  # fmt: skip
    assert [r.split(" | ")[3:5] for r in rows] == [["1", "4.800"], ["1", "5.000"], ["1", "3.100"]]


def test_a_physics_reference_evaluated_for_two_seeds_is_one_row_unless_they_differ(tmp_path):
    """A chain run for seed 1 evaluates the references again (nothing trains): the same numbers are shown once, in
    the main and curve tables; seeds that disagree stay rows of the mean."""
    for seed in (0, 1):
        write_run(tmp_path, "physics", f"model=constant_velocity,K=1,seed={seed}", "none", [4.6, 4.7, 4.8], seed=seed,
                  model="ConstantVelocity", K=1)  # fmt: skip
        write_run(tmp_path, "physics", f"model=physics_fan,K=5,seed={seed}", "none", [2.5, 2.6, 2.7 + 0.1 * seed],
                  seed=seed, model="PhysicsFan")  # fmt: skip
        write_run(tmp_path, "converge", f"seed={seed}", "none", [1.0, 1.1, 1.2], seed=seed)
    sweeps = {"physics": SWEEPS["physics"], "converge": {"train": [], "table": "curve", "title": "Curve"}}
    text = collect_tables(tmp_path, sweeps).read_text()
    physics_table, curve = text.split("### Curve")
    rows = [line for line in physics_table.splitlines() if line.startswith("| physics:")]
    assert [r.split(" | ")[0] for r in rows] == ["| physics: constant_velocity (K=1)", "| physics: physics_fan (K=5)"]
    assert [r.split(" | ")[3:5] for r in rows] == [["1", "4.800"], ["2", "2.750 ± 0.071"]]
    assert curve.count("| physics: constant_velocity (K=1) |") == 1 and curve.count("| physics: physics_fan") == 2


def test_every_table_kind_with_seeds_intervals_and_physics_rows(tmp_path):
    write_run(tmp_path, "physics", "model=constant_velocity", "none", [4.0, 4.5, 4.9], model="ConstantVelocity")
    for seed in (0, 1, 2):
        base = scenario_errors(2.0, seed)
        d = write_run(tmp_path, "converge", f"seed={seed}", "none", base.mean(0).tolist(), seed=seed,
                      per_scenario=base, predictor_epochs=9)  # fmt: skip
        (d / "curve.csv").write_text("epoch,val/minADE\n0,3.0\n1,2.5\n2,2.1\n3,2.099\n")
        schedule, limit = ("CosineAnnealingLR", 4) if seed == 2 else ("ReduceLROnPlateau", 40)  # seed 2: a schedule's end
        (d / "config.yaml").write_text("callbacks:\n  early_stopping:\n    min_delta: 0.005\n    patience: 3\n"
                                       f"trainer:\n  max_epochs: {limit}\n"
                                       f"scheduler:\n  _target_: torch.optim.lr_scheduler.{schedule}\n")  # fmt: skip
        write_run(tmp_path, "main", f"head=ret_c,seed={seed}", "ret_c", (base * 0.8).mean(0).tolist(), seed=seed,
                  per_scenario=base * 0.8, predictor_epochs=9)  # fmt: skip
        write_run(tmp_path, "main", f"head=ret_s,seed={seed}", "ret_s", base.mean(0).tolist(), seed=seed,
                  per_scenario=base + zero_mean_noise(base.shape, seed), predictor_epochs=9)  # fmt: skip
    rung = scenario_errors(3.0, 7)
    write_run(tmp_path, "budget", "epochs=001,head=none,seed=0", "none", [3.0, 3.0, 3.0], predictor_epochs=1,
              per_scenario=rung)  # fmt: skip
    write_run(tmp_path, "budget", "epochs=001,head=ret_c,seed=0", "ret_c", [2.0, 2.0, 1.5], predictor_epochs=1,
              per_scenario=rung * 0.5)  # fmt: skip
    base0 = scenario_errors(2.0, 0)
    write_run(tmp_path, "buffer", "B=1,head=ret_c,seed=0", "ret_c", (base0 * 0.9).mean(0).tolist(), b=1,
              per_scenario=base0 * 0.9)  # fmt: skip
    write_run(tmp_path, "ood", "seed=0", "none", [2.5, 2.5, 2.6], agent_dropout=0.1)
    write_run(tmp_path, "ood", "head=ret_c,seed=0", "ret_c", [2.0, 1.8, 1.7], agent_dropout=0.1)
    text = collect_tables(tmp_path, SWEEPS).read_text()
    # physics first in every table of its data set
    main = text.split("### Main")[1].split("###")[0]
    assert main.index("physics: constant_velocity (K=5)") < main.index("baseline (no retrospection)") < main.index("Ret-C")
    # three seeds: mean ± std, a paired interval; Ret-S equal to the baseline up to noise: the interval contains 0
    ret_c = next(line for line in main.splitlines() if line.startswith("| Ret-C"))
    assert "| 3 |" in ret_c and " ± " in ret_c and "-20.0 %" in ret_c and "contains 0" not in ret_c
    assert "contains 0" in next(line for line in main.splitlines() if line.startswith("| Ret-S"))
    # the curve: last epoch's change against the best before it
    assert "| 0 | 4 |" in text and "-0.05 %" in text
    assert "EarlyStopping stops once 3 epochs in a row miss the best by 0.005 m." in text  # read from the run's config
    # what ended each training, and its schedule: EarlyStopping before the limit, else the limit
    curve_rows = {line[:9]: line for line in text.splitlines() if line.startswith(("| 0 | 4 |", "| 2 | 4 |"))}
    assert "| -0.05 % | EarlyStopping | ReduceLROnPlateau |" in curve_rows["| 0 | 4 |"]
    assert "| -0.05 % | its epoch limit (4) | CosineAnnealingLR |" in curve_rows["| 2 | 4 |"]
    # budget rows by predictor epochs, the converged seed-0 point borrowed from converge/main
    budget = text.split("### Budget")[1].split("###")[0]
    assert "| 1 | 3.000 |" in budget and "| 9 |" in budget and "-50.0 %" in budget
    # each head's paired interval against its own rung's baseline (half its error on every scenario)
    rung_row = next(line for line in budget.splitlines() if line.startswith("| 1 |"))
    half = -0.5 * rung[:, -1].mean()
    assert f"| -50.0 % | {half:+.3f} [" in rung_row and "contains 0" not in rung_row
    # the buffer ablation (seed 0 only) is paired with seed 0's baseline, and its B=6 row is seed 0's main run
    buffer = text.split("### Buffer")[1].split("###")[0]
    rows = [line.split(" | ") for line in buffer.splitlines() if line.startswith("| ")][1:]
    assert [(r[0], r[2], r[3]) for r in rows] == [("| physics: constant_velocity (K=5)", "-", "1"),
                                                  ("| baseline (no retrospection)", "-", "1"), ("| Ret-C", "1", "1"),
                                                  ("| Ret-C", "6", "1")]  # fmt: skip
    assert rows[1][4] == f"{base0[:, -1].mean():.3f}" and rows[3][4] == f"{0.8 * base0[:, -1].mean():.3f}"
    assert rows[2][5] == "-10.0 %" and "contains 0" not in rows[2][6] and rows[3][5] == "-20.0 %"
    longer = f"the next shorter one (paired, final-step minADE, m): B=1 -> 6 {-0.1 * base0[:, -1].mean():+.3f} ["
    assert longer in buffer
    assert "Training seed 0 (mean" in buffer and "Training seeds 0, 1, 2 (mean" in main  # which seeds, not just how many
    assert "predictor checkpoint after 9 (seed 0), 9 (seed 1), 9 (seed 2) epochs" in main  # each seed's own budget
    assert text.split("### Physics")[1].split("###")[0].rstrip().endswith("Nothing trained.")  # no seeds, no interval
    # and the physics reference first in the curve, budget and buffer tables too (a value in each of its columns)
    rows = {"Converged": "| - | 4.900 | - | - | - | - |", "Budget": "| 4.900 | - | - | - | - | - | - |"}
    for table, row in rows.items():
        lines = text.split(f"### {table}")[1].split("###")[0].splitlines()
        below_header = lines[next(i for i, line in enumerate(lines) if line.startswith("|---")) + 1]
        assert below_header == f"| physics: constant_velocity (K=5) {row}", table
    ood = text.split("### OOD")[1]
    assert "agent dropout 0.1" in ood and "avoids 78 % of the degradation" in ood
    figures = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert figures == ["budget.png", "buffer.png", "converge_curve.png", "main_per_step.png", "ood_per_step.png"]
    assert all((tmp_path / "figures" / f).stat().st_size > 5000 for f in figures)


def test_an_ood_table_says_what_was_missed_and_whether_the_degradation_and_its_recovery_are_measurable(tmp_path):
    sweeps = {"converge": {"train": [], "table": "curve", "title": "Converged"}, "main": {"train": [], "title": "Main"},
              "ood": {"eval": [], "reference": ["converge", "main"], "title": "OOD"},
              "mild": {"eval": [], "reference": ["converge", "main"], "title": "Mild"}}  # fmt: skip
    base = scenario_errors(1.0, 1)
    missed = {"rollouts": 200, "rollouts_missing_agents": 150, "agents": 3000, "agents_missed": 300}

    def runs(into: str, base_errors, head_errors, **extra) -> None:
        for head, errors in (("none", base_errors), ("ret_c", head_errors)):
            write_run(tmp_path, into, f"head={head},seed=0", head, errors.mean(0).tolist(), per_scenario=errors, **extra)

    runs("converge", base, base * 0.9)  # in distribution; the head's run stands in main's place
    (tmp_path / "main").mkdir()
    (tmp_path / "converge" / "head=ret_c,seed=0").rename(tmp_path / "main" / "head=ret_c,seed=0")
    # under the shift the baseline degrades by 0.3 m on every scenario, the head by 0.1 m: two thirds avoided
    runs("ood", base + 0.3, base * 0.9 + 0.1, agent_dropout=0.1, agents_missed=missed)
    # a mild shift: no more than noise (centred), so there is no share to speak of
    runs("mild", base + zero_mean_noise(base.shape, 3), base * 0.9 + zero_mean_noise(base.shape, 4), agent_dropout=0.1)
    text = collect_tables(tmp_path, sweeps).read_text()
    ood, mild = text.split("### OOD")[1].split("###")[0], text.split("### Mild")[1]
    assert "300 of 3,000 non-target agents missed (10.0 %), in 150 of 200 rollouts" in ood
    assert "avoids 67 % of the degradation (+0.200 m, 95 % CI [+0.200, +0.200])" in ood
    assert "does not measurably degrade here" in mild and "contains 0" in mild and "avoids" not in mild


def test_the_budget_heads_with_their_buffer_hidden_measure_what_needs_the_buffer(tmp_path):
    rung = scenario_errors(3.0, 7)
    base = write_run(tmp_path, "budget", "epochs=001,head=none,seed=0", "none", [3.0, 3.0, 3.0], predictor_epochs=1,
                     per_scenario=rung, checkpoint=str(tmp_path / "ladder.ckpt"))  # fmt: skip
    head = write_run(tmp_path, "budget", "epochs=001,head=ret_c,seed=0", "ret_c", [2.0, 2.0, 1.5], predictor_epochs=1,
                     per_scenario=rung * 0.5, checkpoint=str(tmp_path / "head.ckpt"))  # fmt: skip
    for run in (base, head):
        Path(json.loads((run / "metrics.json").read_text())["checkpoint"]).write_bytes(b"x")
    # only the heads are evaluated with their buffer hidden: a baseline reads no buffer
    spec = {"eval": ["eval.blank_buffer=true"], "of": "budget", "heads_only": True}
    jobs = plan_sweep("blank_budget", spec, [0], [], [], Runs(tmp_path))
    assert [(j.name, j.source) for j in jobs] == [("epochs=001,head=ret_c,seed=0", "budget/epochs=001,head=ret_c,seed=0")]
    assert jobs[0].overrides[:2] == [f"ckpt_path='{tmp_path / 'head.ckpt'}'", "eval.blank_buffer=true"]
    assert len(plan_sweep("blank_budget", {**spec, "heads_only": False}, [0], [], [], Runs(tmp_path))) == 2
    write_run(tmp_path, "blank_budget", "epochs=001,head=ret_c,seed=0", "ret_c", [2.4, 2.4, 2.4], predictor_epochs=1,
              per_scenario=rung * 0.8, blank_buffer=True)  # fmt: skip
    sweeps = {"budget": SWEEPS["budget"],
              "blank_budget": {"eval": [], "table": "budget", "baseline_from": ["budget"], "title": "Hidden"}}
    text = collect_tables(tmp_path, sweeps).read_text()
    row = next(line for line in text.split("### Hidden")[1].splitlines() if line.startswith("| 1 |"))
    adds = -0.3 * rung[:, -1].mean()  # as trained (half the baseline's error) minus hidden (0.8 of it)
    assert row.startswith(f"| 1 | 3.000 | 1.500 | 2.400 | {adds:+.3f} [") and row.endswith("| 60 % |")
    assert (tmp_path / "figures" / "blank_budget.png").stat().st_size > 5000


def test_collect_without_runs_says_what_to_do(tmp_path):
    with pytest.raises(FileNotFoundError, match="stage=run"):
        collect_tables(tmp_path)


@pytest.mark.parametrize("profile", ["smoke", "quick", "full", "paper"])
def test_every_profile_names_valid_sweeps_whose_runs_compose(profile):
    """Every sweep of every profile is well formed, and each of its grid points composes as a train/eval config."""
    from pathlib import Path

    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from retrospect.config.schema import project_root, register_configs
    from retrospect.tables.__main__ import budgets_of, sweeps_of
    from retrospect.tables.plan import SWEEP_KEYS, _as_grids, sweep_seeds

    register_configs()
    conf = str(Path(project_root()) / "conf")
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        cfg = compose("tables", overrides=[f"profile={profile}"])
        sweeps = sweeps_of(cfg)
        budgets = budgets_of(cfg)
        for name, spec in sweeps.items():
            assert set(spec) <= SWEEP_KEYS and ("train" in spec) != ("eval" in spec), name
            assert sweep_seeds(spec, list(cfg.profile.seeds)), f"{name}: its seeds are none of the profile's"
            assert set(budgets) <= set(sweeps), f"budgets for sweeps the profile does not run: {set(budgets) - set(sweeps)}"
            kind = "train" if "train" in spec else "eval"
            if kind == "eval" and spec.get("of"):
                continue  # overrides of a checkpoint's evaluation: composed on top of the checkpoint by retrospect.eval
            for grid in _as_grids(spec[kind]):  # the first point of each grid (the others differ in values only)
                extra = list(cfg.profile.common) + (budgets.get(name, []) if kind == "train" else [])
                compose(kind, overrides=[*expand_grid(grid)[0], *extra])


def test_the_quick_profile_runs_every_sweep_of_the_full_profile():
    """`PROFILE=quick` regenerates every table and figure the README shows: each full sweep at a small budget."""
    from pathlib import Path

    from omegaconf import OmegaConf

    from retrospect.config.schema import project_root

    quick, full = (OmegaConf.load(Path(project_root()) / "conf" / "profile" / f"{name}.yaml") for name in ("quick", "full"))
    assert set(full.experiments) - set(quick.experiments) == set()


def test_a_head_has_one_colour_in_both_panels_of_the_budget_figure(tmp_path, monkeypatch):
    from retrospect.tables import figures

    captured = []
    monkeypatch.setattr(figures, "_save", lambda fig, axes, path, title: captured.extend(axes))
    recs = [{"head": h, "predictor_epochs": e, "minADE": [v]} for e, (b, s, c) in {1: (2.0, 1.5, 1.2), 2: (1.5, 1.3, 1.2)}.items()
            for h, v in (("none", b), ("ret_s", s), ("ret_c", c))]  # fmt: skip
    hidden = [{**r, "minADE": [r["minADE"][0] + 0.1]} for r in recs if r["head"] == "ret_c"]
    figures.plot_budget(recs, [], tmp_path / "budget.png", "budget", hidden)
    left, right = ({line.get_label(): line.get_color() for line in ax.get_lines()} for ax in captured)
    assert set(right) == {"Ret-S", "Ret-C", "Ret-C (buffer hidden)"} and all(right[h] == left[h] for h in right)
    assert right["Ret-C (buffer hidden)"] == right["Ret-C"]  # the same head, dashed


def test_the_buffer_figure_draws_a_physics_reference_near_its_scale_and_names_a_far_one_with_its_value(tmp_path, monkeypatch):
    from retrospect.tables import figures

    captured = []
    monkeypatch.setattr(figures, "_save", lambda fig, axes, path, title, legend_at: captured.extend(axes))
    heads = [{"head": "ret_c", "B": b, "minADE": [v]} for b, v in ((1, 0.95), (2, 0.9), (6, 0.85))]
    physics = [{"run_dir": f"/r/physics/model={m}", "K": k, "minADE": [v]} for m, k, v in
               (("constant_velocity", 1, 4.8), ("physics_fan", 5, 1.05))]  # fmt: skip
    figures.plot_buffer(heads, [{"head": "none", "minADE": [1.0]}], physics, tmp_path / "buffer.png", "buffer")
    (ax,) = captured
    drawn = {line.get_label(): list(line.get_ydata()) for line in ax.get_lines()}
    assert drawn["Ret-C"] == [0.95, 0.9, 0.85] and drawn["physics_fan (K=5)"] == [1.05, 1.05]
    assert drawn["constant_velocity (K=1): 4.800 (off the scale)"] == []  # in the legend, not on the axes


def test_the_curve_figure_draws_each_seeds_validation_curve_and_its_learning_rate_in_its_colour(tmp_path, monkeypatch):
    from retrospect.tables import figures

    captured = []
    monkeypatch.setattr(figures, "_save", lambda fig, axes, path, title: captured.append(fig))
    recs = []
    for seed, (val, lr) in enumerate((([2.0, 1.5, 1.4], [1e-3, 1e-3, 3e-4]), ([2.2, 1.6, 1.5], [1e-3, 3e-4, 3e-4]))):
        (tmp_path / f"seed={seed}").mkdir()
        pd.DataFrame({"epoch": range(3), "val/minADE": val, "lr": lr}).to_csv(tmp_path / f"seed={seed}/curve.csv", index=False)
        recs.append({"run_dir": str(tmp_path / f"seed={seed}"), "seed": seed})
    physics = [{"run_dir": "/r/physics/model=constant_velocity", "K": 1, "minADE": [4.8]}]
    figures.plot_curves(recs, physics, tmp_path / "curve.png", "curve")
    (fig,) = captured
    curves, rates = fig.axes
    drawn = {line.get_label(): line for line in curves.get_lines()}
    assert list(drawn["seed 1"].get_ydata()) == [2.2, 1.6, 1.5] and list(drawn["seed 1"].get_xdata()) == [1, 2, 3]
    assert "constant_velocity (K=1)" in drawn
    assert [list(line.get_ydata()) for line in rates.get_lines()] == [[1e-3, 1e-3, 3e-4], [1e-3, 3e-4, 3e-4]]
    assert [line.get_color() for line in rates.get_lines()] == [drawn["seed 0"].get_color(), drawn["seed 1"].get_color()]
    assert rates.get_yscale() == "log"


def test_the_per_step_figure_draws_each_model_over_its_baseline_beside_the_absolute_errors(tmp_path, monkeypatch):
    from retrospect.tables import figures

    captured = []
    monkeypatch.setattr(figures, "_save", lambda fig, axes, path, title: captured.append(axes))
    recs = [{"head": h, "B": 6, "model": "LAformer", "minADE": v}
            for h, v in (("none", [2.0, 2.0]), ("ret_s", [2.0, 1.5]), ("ret_c", [1.8, 1.0]))]  # fmt: skip
    baselines = lambda runs: [r for r in recs if r["head"] == "none"]  # noqa: E731
    figures.plot_steps(recs, [], tmp_path / "steps.png", "steps", baselines)
    (left, right), = captured
    ratios = {line.get_label(): list(line.get_ydata()) for line in right.get_lines()}
    assert ratios == {"Ret-S": [1.0, 0.75], "Ret-C": [0.9, 0.5], "its baseline": [1.0, 1.0]}
    assert len(left.get_lines()) == 3
    figures.plot_steps(recs, [], tmp_path / "steps.png", "steps")  # no baselines to divide by: one panel
    assert len(captured[-1]) == 1


def test_a_head_on_fewer_seeds_than_its_baseline_is_compared_with_the_baseline_of_its_own_seeds(tmp_path):
    # seed 1 of the baseline has finished, its heads have not: Ret-C (seed 0) against seed 0's baseline, not the mean
    seed0, seed1 = scenario_errors(0.8, 0), scenario_errors(1.0, 1)
    write_run(tmp_path, "converge", "seed=0", "none", seed0.mean(0).tolist(), per_scenario=seed0)
    write_run(tmp_path, "converge", "seed=1", "none", seed1.mean(0).tolist(), seed=1, per_scenario=seed1)
    write_run(tmp_path, "main", "head=ret_c,seed=0", "ret_c", (seed0 * 0.9).mean(0).tolist(), per_scenario=seed0 * 0.9)
    text = collect_tables(tmp_path, {n: SWEEPS[n] for n in ("converge", "main")}).read_text()
    main = text.split("### Main")[1]
    baseline = next(line for line in main.splitlines() if line.startswith("| baseline"))
    assert "| 1 | " in baseline and " ± " not in baseline  # the row it is compared with: seed 0 (the curve table has both)
    ret_c = next(line for line in main.splitlines() if line.startswith("| Ret-C"))
    assert "| -10.0 % |" in ret_c and "| 0.90 / 0.90 / 0.90 |" in ret_c


def test_a_one_stage_head_is_compared_with_the_same_head_in_two_stages_seed_by_seed(tmp_path):
    # one stage: Ret-C 5 % below its two-stage self on seed 0; seed 1 has no one-stage run, Ret-S none in two stages
    base, two = scenario_errors(0.8, 0), scenario_errors(0.8, 0) * 0.9
    write_run(tmp_path, "converge", "seed=0", "none", base.mean(0).tolist(), per_scenario=base)
    write_run(tmp_path, "main", "head=ret_c,seed=0", "ret_c", two.mean(0).tolist(), per_scenario=two)
    two_seed1 = scenario_errors(1.0, 1)
    write_run(tmp_path, "main", "head=ret_c,seed=1", "ret_c", two_seed1.mean(0).tolist(), seed=1, per_scenario=two_seed1)
    write_run(tmp_path, "one_stage", "head=ret_c,seed=0", "ret_c", (two * 0.95).mean(0).tolist(), per_scenario=two * 0.95)
    write_run(tmp_path, "one_stage", "head=ret_s,seed=0", "ret_s", (base * 0.97).mean(0).tolist(), per_scenario=base * 0.97)
    sweeps = {n: SWEEPS[n] for n in ("converge", "main")}
    sweeps["one_stage"] = {"train": [], "baseline_from": "converge", "against": "main", "title": "One stage"}
    table = collect_tables(tmp_path, sweeps).read_text().split("### One stage")[1]
    notes = [line for line in table.splitlines() if " of `main` " in line]
    assert len(notes) == 1 and notes[0].startswith("Ret-C here against Ret-C of `main` (training seeds 0): ")
    diff = -0.05 * two[:, -1].mean()
    assert f"{(two * 0.95)[:, -1].mean():.3f} against {two[:, -1].mean():.3f} m at the final step" in notes[0]
    mean, low, high = (float(v) for v in notes[0].split("95 % CI: ")[1].replace("[", "").replace("]", "")
                       .replace(",", "").split()[:3])  # fmt: skip
    assert mean == pytest.approx(diff, abs=5e-4) and low < mean < high < 0


def test_a_seed_without_its_own_baseline_borrows_it_and_is_never_paired_with_another_seeds(tmp_path):
    # a diagnostic sweep evaluated seed 0's baseline again but not seed 1's: seed 1's comes from baseline_from
    seed0, seed1 = scenario_errors(0.8, 0), scenario_errors(1.0, 1)
    for sweep in ("memory", "blank"):
        write_run(tmp_path, sweep, "head=none,seed=0", "none", seed0.mean(0).tolist(), per_scenario=seed0)
        for seed, errors in ((0, seed0), (1, seed1)):
            write_run(tmp_path, sweep, f"head=ret_c,seed={seed}", "ret_c", (errors * 1.1).mean(0).tolist(), seed=seed,
                      per_scenario=errors * 1.1)  # fmt: skip
    write_run(tmp_path, "memory", "head=none,seed=1", "none", seed1.mean(0).tolist(), seed=1, per_scenario=seed1)
    sweeps = {"memory": {"train": [], "title": "Memory"}, "blank": {"eval": [], "title": "Hidden"}}
    alone = collect_tables(tmp_path, sweeps).read_text().split("### Hidden")[1]
    ret_c = next(line for line in alone.splitlines() if line.startswith("| Ret-C"))
    assert ret_c.split(" | ")[6] == ""  # seed 1 has no baseline here: no interval, rather than one against seed 0's
    sweeps["blank"]["baseline_from"] = "memory"
    hidden = collect_tables(tmp_path, sweeps).read_text().split("### Hidden")[1]
    baseline = next(line for line in hidden.splitlines() if line.startswith("| baseline"))
    ret_c = next(line for line in hidden.splitlines() if line.startswith("| Ret-C"))
    assert "| 2 | " in baseline and "| +10.0 % |" in ret_c and "| 1.10 / 1.10 / 1.10 |" in ret_c
    assert ret_c.split(" | ")[6].startswith("+0.0")  # paired seed by seed: 10 % of each seed's own errors
