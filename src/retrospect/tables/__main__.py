"""``python -m retrospect.tables [profile=quick|full|paper] [stage=run|collect|all|status]`` (``make reproduce-tables``).

Stage ``run`` runs the profile's experiments, each sweep as soon as those it takes its predictor or runs from have
finished (tables/schedule.py): every job is a ``retrospect.train`` / ``retrospect.eval`` run into
``<out_dir>/<sweep>/<job>/``, skipped when finished and resumed from its last checkpoint when interrupted, so a rerun
continues where the last one stopped; each finished run's small files are published to ``results_dir`` (tracked).
Stage ``collect`` writes ``<results_dir>/tables.md`` and ``<results_dir>/figures/*.png`` from the published files
alone. Stage ``status`` prints, per sweep and seed, the jobs done and to run or what it waits for, and runs nothing.
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from retrospect.cli_errors import report_named_errors
from retrospect.config.schema import project_root, register_configs
from retrospect.tables.collect import collect_tables
from retrospect.tables.job_server import JobServer
from retrospect.tables.plan import Job, PlanError, Runs, plan_sweep, run_again, run_seed
from retrospect.tables.record import on_record
from retrospect.tables.runner import progress, publish, run_job, write_drivers
from retrospect.tables.schedule import run_sweeps, status

log = logging.getLogger("retrospect.tables")
register_configs()


def sweeps_of(cfg: DictConfig) -> dict:
    """conf/tables.yaml's sweeps with the profile's replacements (``profile.sweeps``) merged over them: keys a sweep
    lacks may be added (e.g. its ``seeds``); plan_sweep names any that no sweep has."""
    sweeps = cfg.sweeps.copy()
    OmegaConf.set_struct(sweeps, False)
    sweeps = OmegaConf.merge(sweeps, cfg.profile.sweeps)
    return {n: OmegaConf.to_container(sweeps[n]) for n in cfg.profile.experiments}


def budgets_of(cfg: DictConfig) -> dict[str, list[str]]:
    """The profile's overrides per sweep (``profile.overrides``; one may name another's: ``head_seed: ${.main}``)."""
    return OmegaConf.to_container(cfg.profile.overrides, resolve=True) or {}


def planner(cfg: DictConfig, sweeps: dict, out_dir: Path, results_dir: Path) -> dict:
    """The arguments the scheduler shares between ``run`` and ``status``: seeds, the plan of a unit from the run
    directories and from the published record, which jobs are on record, the seeds of the runs there, how a job on
    record is made again."""
    budgets = budgets_of(cfg)
    local, record = Runs(out_dir), Runs(results_dir, published=True)

    def planned_from(runs: Runs):
        return lambda name, seed: plan_sweep(name, sweeps[name], [seed], list(cfg.profile.common), budgets.get(name, []), runs)

    return {"seeds": list(cfg.profile.seeds), "plan": planned_from(local), "plan_record": planned_from(record),
            "on_record": lambda job: on_record(job, results_dir),
            "run_again": lambda job, epochs: run_again(job, results_dir, epochs),
            "seeds_on_disk": lambda sweep: {run_seed(d) for runs in (local, record) for d in runs.finished([sweep])}}  # fmt: skip


def run_experiments(cfg: DictConfig, sweeps: dict, out_dir: Path, results_dir: Path) -> None:
    """Every sweep of the profile, seed by seed, each once the runs it depends on have finished (tables/schedule.py)."""
    def publish_job(job: Job, run_dir: Path) -> None:
        if not job.partial:  # a training made again only partly has no final numbers to compare with its record
            publish(run_dir, out_dir, results_dir, keep_record=job.again, source=job.source)

    server = JobServer(Path(project_root()))  # the jobs start as forks of one process that has imported them
    for name, spec in sweeps.items():  # a sweep's hidden drivers (tables/drivers.py): its val networks simulated again
        if spec.get("drivers") is not None:
            into = spec.get("into") or name
            write_drivers(spec["drivers"], list(cfg.profile.common), results_dir / into, out_dir / into, server)
    run_sweeps(sweeps, **planner(cfg, sweeps, out_dir, results_dir), run_job=lambda job: run_job(job, out_dir, server),
               publish=publish_job, cores=cfg.cores)


@hydra.main(version_base="1.3", config_path=str(Path(project_root()) / "conf"), config_name="tables")
@report_named_errors
def main(cfg: DictConfig) -> None:
    out_dir, results_dir = Path(cfg.out_dir), Path(cfg.results_dir)
    if cfg.stage not in ("run", "collect", "all", "status"):
        raise PlanError(f"stage must be run, collect, all or status, got {cfg.stage!r}")
    unknown = [n for n in cfg.profile.experiments if n not in cfg.sweeps and n not in cfg.profile.sweeps]
    if unknown:
        raise PlanError(f"profile '{cfg.profile.name}' names experiments {unknown} that are not sweeps of conf/tables.yaml "
                        f"({list(cfg.sweeps)})")  # fmt: skip
    sweeps = sweeps_of(cfg)
    if cfg.stage == "status":  # what is done and what waits, nothing runs
        print("\n".join(status(sweeps, **planner(cfg, sweeps, out_dir, results_dir), is_done=lambda job: job.finished(out_dir),
                               progress=lambda job: progress(job, out_dir))))  # fmt: skip
    if cfg.stage in ("run", "all"):
        run_experiments(cfg, sweeps, out_dir, results_dir)
    if cfg.stage in ("collect", "all"):
        path = collect_tables(results_dir, sweeps, cfg.profile.caption)
        print(f"wrote {path} and {results_dir / 'figures'}/")


if __name__ == "__main__":
    main()
