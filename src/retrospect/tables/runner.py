"""Runs the jobs of the plan (skipping finished ones, resuming interrupted ones) and publishes their small files.

Each job is a command (``retrospect.train resume=true`` or ``retrospect.eval``) into its own run directory under
``out_dir`` (checkpoints, logs: not tracked), run as a fork of the job server (tables/job_server.py: the imports
done once) or as its own subprocess, with the same numbers. A finished run's small files are copied to
``results_dir``, which is tracked, so the tables rebuild on a fresh clone: metrics.json, per_scenario.npz, the
composed config and overrides, the validation curve (curve.csv), and which run it read (source.json: a record made
from an earlier run of its source is stale).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import torch

from retrospect.config.schema import project_root
from retrospect.tables.drivers import DRIVERS_FILE, drivers_arguments
from retrospect.tables.job_server import JobServer
from retrospect.tables.plan import PARTIAL_METRICS, Job
from retrospect.tables.record import stamp_source
from retrospect.utils.csv_log import read_csv_log

log = logging.getLogger("retrospect.tables")

#: Files of a run directory that are published (small: no checkpoints, no event files).
PUBLISHED = {"metrics.json": "metrics.json", "per_scenario.npz": "per_scenario.npz",
             ".hydra/config.yaml": "config.yaml", ".hydra/overrides.yaml": "overrides.yaml"}  # fmt: skip


def command(job: Job, out_dir: Path) -> tuple[str, list[str]]:
    """The job as ``python -m <module> <args>``."""
    module = "retrospect.train" if job.kind == "train" else "retrospect.eval"
    resume = ["resume=true", "trainer.enable_progress_bar=false"] if job.kind == "train" else []
    return module, [*job.overrides, *resume, f"hydra.run.dir='{job.run_dir(out_dir)}'"]


def run_job(job: Job, out_dir: Path, server: JobServer | None = None) -> Path:
    """Run the job unless it has finished: in a child of ``server`` (tables/job_server.py), else as a subprocess;
    its output goes to ``<out_dir>/<into>/<name>.log``."""
    run_dir = job.run_dir(out_dir)
    if job.finished(out_dir):
        log.info("done already: %s/%s", job.into, job.name)
        return run_dir
    module, args = command(job, out_dir)
    log.info("%s %s/%s: %s", job.kind, job.into, job.name, " ".join([sys.executable, "-m", module, *args]))
    run_dir.mkdir(parents=True, exist_ok=True)
    log_path = run_dir.parent / f"{job.name}.log"
    if server is not None:
        returncode = server.run(module, args, log_path, job.threads)
    else:
        env = dict(os.environ, OMP_NUM_THREADS=str(job.threads))
        with open(log_path, "a") as out:
            returncode = subprocess.run([sys.executable, "-m", module, *args], cwd=project_root(), env=env, stdout=out,
                                        stderr=subprocess.STDOUT).returncode  # fmt: skip
    if returncode != 0:
        raise RuntimeError(f"{job.kind} {job.into}/{job.name} failed (exit {returncode}); see {log_path}")
    if job.partial:  # stopped before its best epoch: not finished, so that a reader of later epochs resumes it
        (run_dir / "metrics.json").replace(run_dir / PARTIAL_METRICS)
        log.info("%s/%s made again as far as its readers need; its metrics are in %s", job.into, job.name, PARTIAL_METRICS)
    return run_dir


def write_drivers(overrides: list[str], common: list[str], results: Path, logs: Path, server: JobServer) -> Path:
    """A sweep's drivers file (tables/drivers.py) in its results directory, written by the data command unless it is
    there already; the command's output goes to ``<logs>/<sweep>_drivers.log``."""
    path = results / DRIVERS_FILE
    if path.is_file():
        log.info("on record: %s", path)
        return path
    args = [*drivers_arguments(overrides, common, path), f"hydra.run.dir='{logs / (results.name + '_drivers')}'"]
    log.info("data %s: %s", results.name, " ".join([sys.executable, "-m", "retrospect.data", *args]))
    logs.mkdir(parents=True, exist_ok=True)
    log_path = logs / f"{results.name}_drivers.log"
    if server.run("retrospect.data", args, log_path, threads=1) != 0:
        raise RuntimeError(f"the drivers of {results.name} were not written; see {log_path}")
    return path


def validation_curve(run_dir: Path) -> pd.DataFrame | None:
    """Per epoch: val/minADE (final step), its mean over steps, and the learning rate, from the CSV log."""
    df = read_csv_log(run_dir)
    if df is None or "val/minADE" not in df:
        return None
    # epochs that trained: the final validation of the best checkpoint (train.py) is logged one epoch later
    trained = [c for c in df.columns if c.startswith("train/") and c.endswith("_epoch")]
    epochs = df.dropna(subset=trained, how="all")["epoch"].unique() if trained else df["epoch"].dropna().unique()
    val = df.dropna(subset=["val/minADE"])
    val = val[val["epoch"].isin(epochs)].groupby("epoch")[["step", "val/minADE", "val/minADE_mean"]].last()
    val = val.reset_index().astype({"epoch": int}).sort_values("step")
    lr_cols = [c for c in df.columns if c.startswith("lr-")]
    if lr_cols:  # LearningRateMonitor's rows carry a step but no epoch: each epoch's rate is the last one before its validation
        lr = df.dropna(subset=[lr_cols[0]])[["step", lr_cols[0]]].sort_values("step").rename(columns={lr_cols[0]: "lr"})
        val = pd.merge_asof(val, lr, on="step")
    return val.drop(columns="step").reset_index(drop=True)


def progress(job: Job, out_dir: Path) -> str:
    """How far a training that is still to run got before it was interrupted: the epochs in its last.ckpt (what a
    resume continues from, not its CSV log, which may be ahead of it) and that epoch's val/minADE; "" before its
    first checkpoint."""
    run_dir = job.run_dir(out_dir)
    last = run_dir / "checkpoints" / "last.ckpt"
    if job.kind != "train" or not last.is_file():
        return ""
    epoch = int(torch.load(last, map_location="cpu", weights_only=True, mmap=True)["epoch"])  # counted from 0
    curve = validation_curve(run_dir)
    val = curve.loc[curve["epoch"] == epoch, "val/minADE"] if curve is not None else pd.Series()
    return f"resumes after epoch {epoch + 1}" + (f", val/minADE {val.iloc[-1]:.3f}" if len(val) else "")


def publish(run_dir: Path, out_dir: Path, results_dir: Path, keep_record: bool = False, source: str = "") -> Path:
    """Copy a finished run's small files to ``results_dir`` under the same relative path, with the fingerprint of the
    ``source`` run it read (``source.json``). With ``keep_record`` (a run made again for its checkpoints) a record
    with the same numbers stays; one with other numbers is replaced, since its readers now read this run's
    checkpoints: the records made from the old one are then stale (``on_record``) and are made anew."""
    target = results_dir / run_dir.relative_to(out_dir)
    if (target / "metrics.json").is_file():  # run again on a new machine: the record should not change
        before, now = (json.loads((d / "metrics.json").read_text())["minADE"] for d in (target, run_dir))
        if before == now and keep_record:
            if not (target / "source.json").is_file():  # the same numbers: read the same source
                stamp_source(target, results_dir, source)
            return target
        if before != now:
            log.warning("%s reran with other numbers than its record: minADE %s, was %s; the record is replaced%s",
                        run_dir, now, before, " and the records that read it are made anew" if keep_record else "")  # fmt: skip
    target.mkdir(parents=True, exist_ok=True)
    for path, name in PUBLISHED.items():
        if (run_dir / path).is_file():
            shutil.copyfile(run_dir / path, target / name)
    curve = validation_curve(run_dir)
    if curve is not None:
        curve.to_csv(target / "curve.csv", index=False)
    stamp_source(target, results_dir, source)
    return target
