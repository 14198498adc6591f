"""The experiment plan of ``python -m retrospect.tables``: each sweep of ``conf/tables.yaml`` expanded into jobs.

A sweep is a mapping (``conf/tables.yaml`` documents the keys):

* ``train: [overrides]`` trains every point of the grid (comma-separated values are swept, Hydra style), or
  ``eval: [overrides]`` evaluates; a list of lists is several grids;
* ``of: <sweep> | [sweeps]``: a ``train`` sweep takes its frozen predictor from the ``head=none`` run of that sweep
  with the same seed (two-stage recipe); an ``eval`` sweep evaluates every finished run of those sweeps
  (``heads_only: true``: only those with a retrospection head, e.g. to hide their buffer);
* ``rungs: [epochs]`` (with ``of``): the predictor is that run's checkpoint after each number of epochs (its
  ``checkpoints/ladder/``), and each rung's baseline is evaluated too;
* ``from_epoch: N`` (with ``of``): every job starts from that run's checkpoint after N epochs (its ladder, written
  while it trains, so the run need not have finished) as ``system.predictor_checkpoint``; the experiment decides
  whether that predictor stays frozen or warm-starts training;
* ``drivers: [data overrides]``: the data command writes the hidden driver of each validation target of that data
  into the sweep's results (tables/drivers.py), and its table shows what the gain follows; ``repeats: true``: a
  main table is followed by whether its heads' gain repeats in an agent's next window (from the sample ids alone);
  ``same_predictor: <sweep>``: by whether it repeats in that sweep's run of the same seed and head (its heads
  trained again with another ``head_seed`` on the same frozen predictor); ``against: <sweep>``: by each head's paired
  difference to the same head of that sweep, seed by seed (one stage against two stages);
* ``seeds: all`` runs every seed of the profile, ``seeds: [2]`` those of the profile's it lists (default: the
  profile's first only); ``into``: the directory (default: name);
* ``threads: N``: the torch threads of each of its training jobs (default 1). Fixed by the plan, not by the machine,
  because the numbers of a CPU training depend on it (reductions split per thread): a rerun gives the record's numbers;
* ``bootstrap: track``: its tables' intervals resample whole tracks, not rollouts (where a track's windows overlap).

Job names are the swept overrides (``head=ret_c,seed=0``; ``epochs=4,...`` on a rung), so a job's directory is
known before it runs: a finished one (its ``metrics.json``) is skipped, an interrupted one resumes. The sources are
looked up in ``Runs``: the run directories, or the published record, which names the same jobs without checkpoints.
"""

from __future__ import annotations

import itertools
import json
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

from omegaconf import DictConfig, ListConfig, OmegaConf

from retrospect.errors import RetrospectError
from retrospect.tables.stats import BOOTSTRAP_UNITS, BY_SCENARIO

#: Where a training made again only partly (``Job.partial``) keeps its metrics: metrics.json marks a finished run.
PARTIAL_METRICS = "metrics.partial.json"

SWEEP_KEYS = {"train", "eval", "of", "heads_only", "rungs", "from_epoch", "seeds", "threads", "into", "table", "title",
              "baseline_from", "reference", "drivers", "repeats", "same_predictor", "against", "bootstrap"}  # fmt: skip


class PlanError(RetrospectError, KeyError):
    """A sweep of conf/tables.yaml is malformed or depends on a sweep that has not produced its runs yet."""


@dataclass
class Job:
    """One ``retrospect.train`` or ``retrospect.eval`` run into ``<out_dir>/<into>/<name>/``."""

    kind: str  # "train" | "eval"
    into: str
    name: str
    overrides: list[str] = field(default_factory=list)
    threads: int = 1  # torch threads (OMP_NUM_THREADS)
    source: str = ""  # the run whose checkpoint it reads (its key): the predictor it starts from, or the run it evaluates
    again: bool = False  # on record, run again only for its checkpoints: the record stays if its numbers agree
    partial: int = 0  # run again only this many epochs, the ladder rungs its readers need: not the record's numbers
    reads_epochs: int | None = None  # the epochs of its source's ladder it reads (a rung, from_epoch); None: the best

    @property
    def key(self) -> str:
        return f"{self.into}/{self.name}"

    def run_dir(self, out_dir: Path) -> Path:
        return out_dir / self.into / self.name

    def finished(self, out_dir: Path) -> bool:
        """It has written metrics.json, or, made again only partly, it has trained as far as its readers need now
        (an earlier partial run may have trained further: its ladder checkpoint after ``partial`` epochs is there)."""
        run_dir = self.run_dir(out_dir)
        if (run_dir / "metrics.json").is_file():
            return True
        far_enough = run_dir / "checkpoints" / "ladder" / f"epoch{self.partial - 1:03d}.ckpt"
        return bool(self.partial) and (run_dir / PARTIAL_METRICS).is_file() and far_enough.is_file()


def run_again(job: Job, record: Path, epochs: int | None = None) -> Job:
    """A job on record, run again for the checkpoints its dependants need: a training stops after the epoch of its
    recorded best checkpoint (later epochs change nothing they read: each starts from that one or an earlier rung),
    or after ``epochs`` when its readers need only its ladder that far (``partial``: the run resumes from there when
    a later reader needs more). Stopping is by ``trainer.max_epochs``, which a cosine schedule's length follows: the
    re-made numbers match the record only for schedules that do not depend on it (the converged baselines'
    ReduceLROnPlateau)."""
    stop, partial = [], 0
    if job.kind == "train":
        ckpt = json.loads((job.run_dir(record) / "metrics.json").read_text()).get("checkpoint") or ""
        if best := re.fullmatch(r"epoch(\d+)\.ckpt", Path(ckpt).name):
            until = int(best[1]) + 1
            partial = epochs if epochs is not None and epochs < until else 0
            stop = [f"trainer.max_epochs={partial or until}"]
    return replace(job, overrides=[*job.overrides, *stop], again=True, partial=partial)


def _as_grids(value) -> list[list[str]]:
    value = OmegaConf.to_container(value) if isinstance(value, (DictConfig, ListConfig)) else value
    if not value:
        return [[]]
    return [list(v) for v in value] if isinstance(value[0], list) else [list(value)]


def expand_grid(overrides: list[str]) -> list[list[str]]:
    """``["a=1,2", "b=x"]`` -> ``[["a=1", "b=x"], ["a=2", "b=x"]]`` (values in quotes or brackets are not split)."""
    axes = []
    for o in overrides:
        key, _, value = o.partition("=")
        if "," in value and value[0] not in "'\"[{" and "(" not in value:
            axes.append([f"{key}={v}" for v in value.split(",")])
        else:
            axes.append([o])
    return [list(p) for p in itertools.product(*axes)]


def job_name(point: list[str], swept: set[str], seed: int | None, extra: str = "") -> str:
    """The grid point's swept overrides (and the seed) as a directory name."""
    parts = ([extra] if extra else []) + [o for o in point if o.partition("=")[0] in swept]
    if seed is not None:
        parts.append(f"seed={seed}")
    return ",".join(parts).replace("/", "_") or "run"


def swept_keys(grid: list[str], multi: bool) -> set[str]:
    """Keys that vary in the grid (all but ``experiment`` when several grids share a sweep)."""
    keys = {o.partition("=")[0] for o in grid if "," in o.partition("=")[2]}
    if multi:
        keys |= {o.partition("=")[0] for o in grid if not o.startswith("experiment=")}
    return keys | {"head"} & {o.partition("=")[0] for o in grid}


def sources(spec: dict) -> list[str]:
    """The sweeps a sweep takes its predictor or runs from (its ``of``: one name or a list)."""
    of = spec.get("of")
    return [of] if isinstance(of, str) else list(of or [])


def sweep_seeds(spec: dict, seeds: list[int]) -> list[int]:
    """The seeds a sweep trains or evaluates: all of the profile's with ``seeds: all``, those of the profile's that a
    list names (a profile pins a sweep to the seed its record is of), else the profile's first."""
    chosen = spec.get("seeds")
    if chosen is None:
        return list(seeds[:1])
    if chosen == "all":
        return list(seeds)
    if not isinstance(chosen, list) or not all(isinstance(s, int) for s in chosen):
        raise PlanError(f"a sweep's seeds must be 'all' or a list of seeds, got {chosen!r}")
    return [s for s in seeds if s in chosen]


def run_seed(run_dir: Path) -> int:
    return json.loads((run_dir / "metrics.json").read_text()).get("seed", 0)


def run_head(run_dir: Path) -> str:
    return json.loads((run_dir / "metrics.json").read_text())["head"]


@dataclass(frozen=True)
class Runs:
    """Where a plan looks up the runs its sweeps take their predictor from or evaluate.

    ``Runs(out_dir)``: the run directories with their checkpoints, what a job needs to run. ``Runs(results_dir,
    published=True)``: the published record (metrics.json, curve.csv; no checkpoints), enough to name a sweep's jobs
    and tell whether all are on record, on a machine where the run directories are gone.
    """

    root: Path
    published: bool = False

    def finished(self, sweeps: list[str]) -> list[Path]:
        return [m.parent for s in sweeps for m in sorted((self.root / s).glob("*/metrics.json"))]

    def key(self, run_dir: Path) -> str:
        """The run's ``Job.key``."""
        return run_dir.relative_to(self.root).as_posix()

    def checkpoint(self, run_dir: Path) -> Path:
        """The checkpoint a run's metrics.json names (best by val/minADE), also when the run directory has moved."""
        ckpt = json.loads((run_dir / "metrics.json").read_text()).get("checkpoint")
        if not ckpt:
            raise PlanError(f"{run_dir}/metrics.json names no checkpoint; rerun that training")
        path = Path(ckpt)
        if self.published or path.is_file():
            return path
        path = run_dir / "checkpoints" / path.name
        if not path.is_file():
            raise PlanError(f"checkpoint {ckpt} of {run_dir} is gone (also not in {path.parent}); rerun that training")
        return path

    def baseline(self, sweeps: list[str], seed: int) -> Path:
        """The single finished ``head=none`` run with this seed under the given sweep directories."""
        runs = [d for d in self.finished(sweeps)
                if json.loads((d / "metrics.json").read_text())["head"] == "none" and run_seed(d) == seed]  # fmt: skip
        if len(runs) != 1:
            raise PlanError(f"expected one finished head=none run with seed={seed} under "
                            f"{[str(self.root / s) for s in sweeps]} to take the predictor from, found {len(runs)}; "
                            f"run sweep {sweeps} first")  # fmt: skip
        return runs[0]

    def ladder_run(self, sweeps: list[str], seed: int) -> Path:
        """The ``head=none`` run with this seed whose ladder checkpoints a sweep reads: the finished one, else the one
        still training or made again only partly (its directory named by the seed alone, as a sweep without swept
        keys names it)."""
        try:
            return self.baseline(sweeps, seed)
        except PlanError:
            training = [d for s in sweeps if ((d := self.root / s / f"seed={seed}") / "checkpoints" / "ladder").is_dir()]
            if len(training) != 1 or self.published:
                raise
            return training[0]

    def ladder(self, run_dir: Path, epochs: int) -> Path | None:
        """The checkpoint after ``epochs`` epochs (ModelCheckpoint names epochs from 0), None if the run stopped
        before (on record: its published curve has fewer epochs), or was made again only partly, as far as the rungs
        that run need."""
        path = run_dir / "checkpoints" / "ladder" / f"epoch{epochs - 1:03d}.ckpt"
        if self.published:
            curve = run_dir / "curve.csv"
            trained = len(curve.read_text().splitlines()) - 1 if curve.is_file() else 0
            return path if epochs <= trained else None
        return path if path.is_file() else None

    def start_checkpoint(self, name: str, spec: dict, of: list[str], seed: int) -> tuple[Path, Path]:
        """The predictor a sweep's jobs start from, with its run: the ``of`` run's best checkpoint, or
        (``from_epoch``) its ladder's."""
        if "from_epoch" not in spec:
            base = self.baseline(of, seed)
            return self.checkpoint(base), base
        base = self.ladder_run(of, seed)
        ckpt = self.ladder(base, int(spec["from_epoch"]))
        if ckpt is None:
            raise PlanError(f"sweep '{name}': {base} has no checkpoint after {spec['from_epoch']} epochs "
                            f"(checkpoints/ladder/) yet; let it train that far first")  # fmt: skip
        return ckpt, base


def plan_sweep(name: str, spec, seeds: list[int], common: list[str], budget: list[str], runs: Runs) -> list[Job]:
    """The jobs of one sweep, their sources looked up in ``runs``; the profile's ``common`` overrides go to every job,
    its ``budget`` to training jobs."""
    spec = OmegaConf.to_container(spec) if isinstance(spec, DictConfig) else dict(spec)
    unknown = set(spec) - SWEEP_KEYS
    if unknown or ("train" in spec) == ("eval" in spec):
        raise PlanError(f"sweep '{name}': give exactly one of train/eval and only keys {sorted(SWEEP_KEYS)}; "
                        f"got {sorted(spec)}")  # fmt: skip
    if spec.get("bootstrap", BY_SCENARIO) not in BOOTSTRAP_UNITS:
        raise PlanError(f"sweep '{name}': bootstrap must be one of {list(BOOTSTRAP_UNITS)}, got {spec['bootstrap']!r}")
    if any(o.lstrip("+").startswith("data.limit_val=") for o in budget):
        raise PlanError(f"sweep '{name}': the profile's overrides (training budgets) set data.limit_val, but the runs a "
                        f"table pairs must see the same validation scenarios; set it in the profile's common")  # fmt: skip
    kind = "train" if "train" in spec else "eval"
    into = spec.get("into") or name
    of = sources(spec)
    use_seeds = sweep_seeds(spec, seeds)
    threads = int(spec.get("threads", 1))
    grids = _as_grids(spec[kind])
    jobs: list[Job] = []
    if kind == "eval" and of:  # every finished run of the source sweeps with one of the seeds, same overrides
        (grid,) = grids
        for run_dir in runs.finished(of):
            if spec.get("heads_only") and run_head(run_dir) == "none":
                continue  # a baseline reads no buffer: its evaluation would repeat its record
            if (seed := run_seed(run_dir)) in seeds:
                ckpt = runs.checkpoint(run_dir)
                jobs.append(Job("eval", into, run_dir.name, [f"ckpt_path='{ckpt}'", *grid, f"seed={seed}", *common],
                                source=runs.key(run_dir)))  # fmt: skip
        if not jobs:
            raise PlanError(f"sweep '{name}': no finished runs with seed in {seeds} under {of} to evaluate; "
                            f"run those sweeps first")  # fmt: skip
        return jobs
    for grid in grids:
        swept = swept_keys(grid, len(grids) > 1)
        for point in expand_grid(grid):
            for seed in use_seeds:
                overrides = [*point, f"seed={seed}", *common] + (budget if kind == "train" else [])
                if not of:
                    jobs.append(Job(kind, into, job_name(point, swept, seed), overrides, threads))
                    continue
                if "rungs" not in spec:
                    ckpt, base = runs.start_checkpoint(name, spec, of, seed)
                    reads = int(spec["from_epoch"]) if "from_epoch" in spec else None
                    jobs.append(Job(kind, into, job_name(point, swept, seed),
                                    [*overrides, f"system.predictor_checkpoint='{ckpt}'"], threads, runs.key(base),
                                    reads_epochs=reads))  # fmt: skip
                    continue
                base = runs.ladder_run(of, seed)  # finished, or made again only as far as the rungs to run
                for epochs in map(int, spec["rungs"]):
                    ckpt = runs.ladder(base, epochs)
                    if ckpt is None:
                        continue  # the baseline converged before this rung (said in the table's caption)
                    rung = f"epochs={epochs:03d}"
                    jobs.append(Job("eval", into, f"{rung},head=none,seed={seed}", [f"ckpt_path='{ckpt}'", f"seed={seed}",
                                    *common], source=runs.key(base), reads_epochs=epochs))  # fmt: skip
                    jobs.append(Job(kind, into, job_name(point, swept, seed, rung),
                                    [*overrides, f"system.predictor_checkpoint='{ckpt}'"], threads, runs.key(base),
                                    reads_epochs=epochs))  # fmt: skip
    # one baseline evaluation per rung even when several heads share it
    unique = list({j.key: j for j in jobs}.values())
    if "rungs" in spec:  # rung by rung, every head of a rung before the next (the order is the scheduler's priority)
        unique.sort(key=lambda j: j.name.partition(",")[0])
    return unique
