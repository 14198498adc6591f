"""``python -m retrospect.tables`` (``make reproduce-tables``): run the paper's experiments and tabulate them.

Stage ``run`` launches each sweep as a Hydra multirun of ``retrospect.train`` into ``<out_dir>/<experiment>/``
(a two-stage sweep first looks up its predictor: the ``head=none`` run of another sweep), then each evaluation:
``retrospect.eval`` with its overrides (agent dropout, blank buffer) on every checkpoint of its source sweep. Stage
``collect`` reads every ``metrics.json`` under ``out_dir`` and writes ``<out_dir>/tables.md`` and a per-step plot.
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, ListConfig

from retrospect.config.schema import project_root, register_configs
from retrospect.tables.collect import collect_tables

log = logging.getLogger("retrospect.tables")
register_configs()


def sweep_spec(name: str, spec) -> tuple[list[str], str, str | None]:
    """A sweep is a list of overrides, or ``{overrides, into (directory, default: its name), predictor_from}``."""
    if isinstance(spec, (list, ListConfig)):
        return list(spec), name, None
    unknown = set(spec) - {"overrides", "into", "predictor_from"}
    if unknown or "overrides" not in spec:
        raise KeyError(f"sweep '{name}': expected a list of overrides or keys overrides/into/predictor_from, got {list(spec)}")
    return list(spec["overrides"]), spec.get("into") or name, spec.get("predictor_from")


def baseline_checkpoint(out_dir: Path, sweep_dir: str) -> Path:
    """The checkpoint of the single ``head=none`` run under ``<out_dir>/<sweep_dir>`` (stage 1 of a two-stage sweep)."""
    runs = [m for m in sorted((out_dir / sweep_dir).glob("*/metrics.json")) if json.loads(m.read_text())["head"] == "none"]
    if len(runs) != 1:
        raise FileNotFoundError(f"expected one head=none run under {out_dir / sweep_dir} to take the predictor from, "
                                f"found {len(runs)}; run sweep '{sweep_dir}' first")  # fmt: skip
    return checkpoint_of(runs[0])


def run_sweep(name: str, spec, extra: list[str], out_dir: Path) -> None:
    overrides, into, predictor_from = sweep_spec(name, spec)
    if predictor_from:
        overrides.append(f"system.predictor_checkpoint='{baseline_checkpoint(out_dir, predictor_from)}'")
    cmd = [sys.executable, "-m", "retrospect.train", "-m", *overrides, *extra,
           f"hydra.sweep.dir={out_dir / into}", "hydra.sweep.subdir=${hydra.job.override_dirname}"]  # fmt: skip
    log.info("sweep %s: %s", name, " ".join(cmd))
    subprocess.run(cmd, check=True, cwd=project_root())


def checkpoint_of(metrics: Path) -> Path:
    """The checkpoint a run's metrics.json names, also when the run directory has been moved since."""
    ckpt = json.loads(metrics.read_text()).get("checkpoint")
    if not ckpt:
        raise FileNotFoundError(f"{metrics} names no checkpoint; rerun that training")
    path = Path(ckpt)
    if not path.is_file():
        path = metrics.parent / "checkpoints" / path.name
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {ckpt} of {metrics} is gone (also not in {path.parent})")
    return path


def run_evals(name: str, source: str, eval_overrides: list[str], out_dir: Path) -> None:
    """Evaluate every checkpoint of sweep ``source`` with ``eval_overrides`` into ``<out_dir>/<name>/``."""
    runs = sorted((out_dir / source).glob("*/metrics.json"))
    if not runs:
        raise FileNotFoundError(f"no runs under {out_dir / source} to evaluate for '{name}'; run sweep '{source}' first")
    for metrics in runs:
        ckpt = checkpoint_of(metrics)
        run_dir = out_dir / name / metrics.parent.name
        cmd = [sys.executable, "-m", "retrospect.eval", f"ckpt_path='{ckpt}'", *eval_overrides,
               f"hydra.run.dir='{run_dir}'"]  # fmt: skip
        log.info("%s: %s", name, " ".join(cmd))
        subprocess.run(cmd, check=True, cwd=project_root())


@hydra.main(version_base="1.3", config_path=str(Path(project_root()) / "conf"), config_name="tables")
def main(cfg: DictConfig) -> None:
    out_dir = Path(cfg.out_dir)
    if cfg.stage not in ("run", "collect", "all"):
        raise ValueError(f"stage must be run, collect or all, got {cfg.stage!r}")
    extra = list(cfg.overrides)
    evals = {name: (spec[0], list(spec[1:])) for name, spec in cfg.evals.items()}
    unknown = [n for n in cfg.experiments if n not in cfg.sweeps and n not in evals]
    if unknown:
        raise KeyError(f"experiments {unknown} are neither sweeps ({list(cfg.sweeps)}) nor evaluations ({list(evals)})")
    if cfg.stage in ("run", "all"):
        for name in cfg.experiments:
            if name in cfg.sweeps:
                run_sweep(name, list(cfg.sweeps[name]), extra, out_dir)
        for name in cfg.experiments:
            if name in evals:
                run_evals(name, *evals[name], out_dir)
    if cfg.stage in ("collect", "all"):
        path = collect_tables(out_dir)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
