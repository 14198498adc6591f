"""Runs the sweeps of a profile as a dependency graph of (sweep, seed) units: a unit starts as soon as the units it
takes its predictor or runs from (its sweep's ``of``, same seed) have finished, and the jobs of all started units
share the profile's ``cores``: a job waits until its ``threads`` of them are free.

Where several jobs wait for cores, the lower seed goes first, then the earlier sweep of the profile: seed 0's
chain (converge -> main -> blank, OOD, budget, ...) before seed 1's baseline, and a free core goes to an independent
chain (Argoverse-like, INTERACTION) meanwhile. A failed unit stops only the units that depend on it; the others
finish, then the failures are raised together.

A machine keeps its run directories only for a while; the published record (``results_dir``, tracked) stays. So a
job on record is not run again, unless a job that still has to run reads its checkpoints: then it runs again
(``plan.run_again``: a training up to its best epoch, or only up to the ladder rungs its readers need), keeping its
record (the same seed, code and threads give the same numbers; where they differ, ``publish`` says so and replaces
the record). A job on record whose source run is made anew is stale: it is made anew too and replaces its record
(``settled``); so is one whose source's record is replaced while the plan runs (checked when its unit starts).
"""

from __future__ import annotations

import logging
import threading
from collections import defaultdict
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

from retrospect.errors import RetrospectError
from retrospect.tables.plan import Job, sources, sweep_seeds

log = logging.getLogger("retrospect.tables")

Unit = tuple[str, int]  # (sweep, seed)


class SweepFailed(RetrospectError, RuntimeError):
    """One or more sweeps failed (their logs are named); the sweeps that did not depend on them have finished."""


def units(sweeps: dict[str, dict], seeds: list[int], seeds_on_disk: Callable[[str], set[int]]) -> dict[Unit, list[Unit]]:
    """Every (sweep, seed) of the plan with the units it depends on, in the profile's order.

    A sweep runs the profile's first seed, or all with ``seeds: all``; an ``eval`` sweep of other sweeps runs the seeds
    of their runs (those in the plan, and those already finished on disk for sources outside it). A unit depends on
    its sources' unit of the same seed, or on all their units if they do not run that seed.
    """
    seeds_of: dict[str, list[int]] = {}
    graph: dict[Unit, list[Unit]] = {}
    for name, spec in sweeps.items():
        of = sources(spec)
        later = [s for s in of if s in sweeps and s not in seeds_of]
        if later:
            raise SweepFailed(f"sweep '{name}' depends on {later}, which come after it in profile.experiments; "
                              f"list them before '{name}'")  # fmt: skip
        if "eval" in spec and of:
            found = set().union(*(seeds_of[s] if s in sweeps else seeds_on_disk(s) for s in of))
            seeds_of[name] = sorted(found) or seeds[:1]  # none: the unit's planning says what to run first
        else:
            seeds_of[name] = sweep_seeds(spec, seeds)
            if not seeds_of[name]:
                log.info("sweep %s: its seeds %s are none of the profile's %s: nothing to run", name, spec["seeds"], seeds)
        for seed in seeds_of[name]:
            graph[(name, seed)] = [(s, x) for s in of if s in sweeps
                                   for x in ([seed] if seed in seeds_of[s] else seeds_of[s])]  # fmt: skip
    return graph


def nothing_on_record(name: str, seed: int) -> list[Job]:
    return []


def mark_again(job: Job, epochs: int | None = None) -> Job:
    return replace(job, again=True)


def dependants_of(graph: dict[Unit, list[Unit]]) -> dict[Unit, list[Unit]]:
    """Each unit's dependants: the graph's edges the other way round."""
    dependants: dict[Unit, list[Unit]] = defaultdict(list)
    for unit, deps in graph.items():
        for dep in deps:
            dependants[dep].append(unit)
    return dependants


@dataclass
class Settled:
    """What a run of the plan has to make, judged job by job from the published record (``settled``)."""

    done: set[Unit] = field(default_factory=set)  # nothing to run
    remade: set[Unit] = field(default_factory=set)  # its sources are not on record: every job is made anew
    fresh: set[str] = field(default_factory=set)  # jobs made anew: not on record, or their source is made anew
    again: set[str] = field(default_factory=set)  # jobs on record made again: a job made anew reads their checkpoints
    needs: dict[str, int | None] = field(default_factory=dict)  # of those: the ladder epochs read (None: the best)

    def need(self, key: str, epochs: int | None) -> None:
        """``key`` is made again for a reader of its ladder up to ``epochs`` (None: of its best checkpoint)."""
        self.again.add(key)
        before = self.needs.get(key, epochs)
        self.needs[key] = None if before is None or epochs is None else max(before, epochs)

    def anew(self, unit: Unit, job: Job, on_record: Callable[[Job], bool]) -> bool:
        return unit in self.remade or job.key in self.fresh or not on_record(job)

    def to_run(self, unit: Unit, planned: list[Job], on_record: Callable[[Job], bool],
               run_again: Callable[[Job, int | None], Job]) -> list[Job]:  # fmt: skip
        """The unit's jobs to run: those made anew as they are, those on record that are needed again by ``run_again``
        (with the ladder epochs their readers need)."""
        return [j if self.anew(unit, j, on_record) else run_again(j, self.needs.get(j.key)) for j in planned
                if self.anew(unit, j, on_record) or j.key in self.again]  # fmt: skip


def settled(graph: dict[Unit, list[Unit]], plan_record: Callable[[str, int], list[Job]],
            on_record: Callable[[Job], bool]) -> Settled:
    """Which jobs are made anew, which are made again, and which units have nothing to run.

    A job is made anew when it is not on record, or when the run it reads is made anew (its record is stale); a unit
    planned from runs that are not on record makes all its jobs anew. A job on record is made again when a job made
    anew (or again) reads its checkpoints: a training only as far as its readers need (the rungs of its ladder they
    read, or its best checkpoint). An evaluation of other sweeps' runs also runs when one of them makes new
    runs (it evaluates those too). Every other unit has nothing to run.
    """
    s, planned = Settled(), {}
    for unit, deps in graph.items():  # sources come first
        jobs = []
        if not any(d in s.remade for d in deps):
            try:
                jobs = plan_record(*unit)
            except RetrospectError:  # its sources are not on record either
                pass
        if not jobs:
            s.remade.add(unit)
            continue
        planned[unit] = jobs
        s.fresh |= {j.key for j in jobs if not on_record(j) or j.source in s.fresh}
    for unit in reversed(list(graph)):  # dependants come later
        if unit in s.remade:  # reads runs of its sources that the record cannot name: any of them, all of each
            for job in (j for d in graph[unit] for j in planned.get(d, [])):
                s.need(job.key, None)
        else:
            for job in planned[unit]:
                if job.source and job.key in s.fresh | s.again:
                    s.need(job.source, job.reads_epochs)
    s.again -= s.fresh

    def evaluates_new_runs(unit: Unit) -> bool:
        evaluation = all(j.kind == "eval" and j.source for j in planned[unit])
        return evaluation and any(j.key in s.fresh for d in graph[unit] for j in planned.get(d, []))

    s.done = {u for u, jobs in planned.items()
              if not any(j.key in s.fresh | s.again for j in jobs) and not evaluates_new_runs(u)}  # fmt: skip
    return s


def status(sweeps: dict[str, dict], seeds: list[int], plan: Callable[[str, int], list[Job]],
           is_done: Callable[[Job], bool], seeds_on_disk: Callable[[str], set[int]] = lambda sweep: set(),
           plan_record: Callable[[str, int], list[Job]] = nothing_on_record,
           on_record: Callable[[Job], bool] = lambda job: False,
           run_again: Callable[[Job, int | None], Job] = mark_again,
           progress: Callable[[Job], str] = lambda job: "") -> list[str]:  # fmt: skip
    """Per unit, one line: its finished and total jobs, or what it waits for, and how far an interrupted job got;
    nothing runs (``stage=status``)."""

    def why(job: Job) -> str:
        got = f" [{p}]" if (p := progress(job)) else ""
        if job.again:
            far = settlement.needs.get(job.key)
            return " (on record; again, for the runs that read it" + (f": up to epoch {far} at most)" if far else ")") + got
        return (" (on record, stale: its source is made anew)" if on_record(job) else "") + got

    graph, lines = units(sweeps, seeds, seeds_on_disk), []
    settlement = settled(graph, plan_record, on_record)
    finished = set(settlement.done)
    for (name, seed), deps in graph.items():
        if (name, seed) in finished:
            lines.append(f"{name}, seed {seed}: on record")
            continue
        waiting = [f"{d} seed {x}" for d, x in deps if (d, x) not in finished]
        if waiting:
            lines.append(f"{name}, seed {seed}: waits for {', '.join(waiting)}")
            continue
        try:
            jobs = plan(name, seed)
        except RetrospectError as err:  # a source outside the plan has not run yet
            lines.append(f"{name}, seed {seed}: cannot be planned yet: {err}")
            continue
        todo = [j for j in settlement.to_run((name, seed), jobs, on_record, run_again) if not is_done(j)]
        if not todo:
            finished.add((name, seed))
        line = f"{name}, seed {seed}: {len(jobs) - len(todo)}/{len(jobs)} done"
        lines.append(line + (f"; to run: {', '.join(j.name + why(j) for j in todo)}" if todo else ""))
    return lines


class Slots:
    """``n`` cores handed out by priority (lower first) to the callers waiting for some: ``run(priority, k, fn)``
    runs ``fn`` once ``k`` are free (at most ``n``: a larger job takes all) and no caller of higher priority waits.
    Closed ones hand out nothing until ``open()``: callers ``queue`` their priorities first, so the first come is
    not the first served."""

    def __init__(self, n: int, closed: bool = False):
        self.n, self.free, self.waiting, self.opened, self.cond = n, n, [], not closed, threading.Condition()

    def queue(self, priority: tuple) -> None:
        with self.cond:
            self.waiting.append(priority)

    def open(self) -> None:
        with self.cond:
            self.opened = True
            self.cond.notify_all()

    def close(self) -> None:
        with self.cond:
            self.opened = False

    def run(self, priority: tuple, cores: int, fn: Callable, *args):
        cores = min(max(1, cores), self.n)
        with self.cond:
            if priority not in self.waiting:
                self.waiting.append(priority)
            self.cond.wait_for(lambda: self.opened and self.free >= cores and min(self.waiting) == priority)
            self.waiting.remove(priority)
            self.free -= cores
            self.cond.notify_all()
        try:
            return fn(*args)
        finally:
            with self.cond:
                self.free += cores
                self.cond.notify_all()


def run_sweeps(sweeps: dict[str, dict], seeds: list[int], plan: Callable[[str, int], list[Job]],
               run_job: Callable[[Job], Path], publish: Callable[[Job, Path], object], cores: int,
               seeds_on_disk: Callable[[str], set[int]] = lambda sweep: set(),
               plan_record: Callable[[str, int], list[Job]] = nothing_on_record,
               on_record: Callable[[Job], bool] = lambda job: False,
               run_again: Callable[[Job, int | None], Job] = mark_again) -> None:  # fmt: skip
    """Plan each unit once its dependencies are done, run its jobs on the shared cores, publish each finished run;
    units on record are skipped (``settled``). Jobs go by seed, then by the profile's order: a seed's chain
    (baseline, heads, their evaluations) finishes before the next seed's baseline takes the cores, so a session that
    ends early leaves whole results, not many half-trained runs. The cores are handed out only while no unit that
    can start has still to queue its jobs (at the start, and when a unit's last job ends: its dependants go next)."""
    graph = units(sweeps, seeds, seeds_on_disk)
    settlement = settled(graph, plan_record, on_record)
    order = {name: i for i, name in enumerate(sweeps)}
    slots = Slots(max(1, cores), closed=True)
    starting, lock = {u for u, deps in graph.items() if not deps}, threading.Lock()
    dependants = dependants_of(graph)
    done: dict[Unit, Future] = {}

    def queued(u: Unit) -> None:
        with lock:
            starting.discard(u)
            if not starting:
                slots.open()

    def last_job_ended(u: Unit) -> None:  # still holding its cores: they go to its dependants next
        with lock:
            ready = [d for d in dependants[u] if all(x == u or (x in done and done[x].done()) for x in graph[d])]
            if ready:
                starting.update(ready)
                slots.close()

    def unit(name: str, seed: int) -> None:
        try:
            chain(name, seed)
        finally:
            queued((name, seed))

    def chain(name: str, seed: int) -> None:
        for dep in graph[(name, seed)]:
            if done[dep].exception() is not None:
                raise SweepFailed(f"sweep '{name}' seed {seed} not run: sweep '{dep[0]}' seed {dep[1]} it depends on failed")
        if (name, seed) in settlement.done:
            if all(map(on_record, plan_record(name, seed))):
                log.info("sweep %s, seed %d: on record", name, seed)
                return
            # a source made again in this run replaced its record with other numbers: records that read it are stale
            log.warning("sweep %s, seed %d: records turned stale in this run (a source was made again with other "
                        "numbers): made anew", name, seed)  # fmt: skip
        planned = plan(name, seed)
        jobs = settlement.to_run((name, seed), planned, on_record, run_again)
        again, stale = sum(j.again for j in jobs), sum(on_record(j) and not j.again for j in jobs)
        log.info("sweep %s, seed %d: %d of %d jobs to run (of those on record: %d skipped, %d run again for the runs "
                 "that read them, %d stale and made anew)", name, seed, len(jobs), len(planned),
                 sum(map(on_record, planned)) - again - stale, again, stale)  # fmt: skip
        errors, priorities = [], [(seed, order[name], i) for i in range(len(jobs))]
        for priority in priorities:
            slots.queue(priority)
        queued((name, seed))
        remaining = [len(jobs)]

        def run(job: Job) -> Path:
            try:
                return run_job(job)
            finally:
                with lock:
                    remaining[0] -= 1
                    last = remaining[0] == 0
                if last:
                    last_job_ended((name, seed))

        with ThreadPoolExecutor(max_workers=len(jobs) or 1) as pool:  # each job waits for its cores by its priority
            futures = [(job, pool.submit(slots.run, priority, job.threads, run, job))
                       for priority, job in zip(priorities, jobs)]  # fmt: skip
            for job, future in futures:
                try:
                    publish(job, future.result())
                except Exception as err:  # the unit's other jobs still run and publish
                    errors.append(f"{job.into}/{job.name}: {err}")
        if errors:
            raise SweepFailed("; ".join(errors))

    if not starting:
        slots.open()
    with ThreadPoolExecutor(max_workers=len(graph) or 1) as chains:
        for name, seed in graph:  # dependencies come earlier, so their futures exist
            done[(name, seed)] = chains.submit(unit, name, seed)
    failures = [f"{n} (seed {s}): {err}" for (n, s), f in done.items() if (err := f.exception()) is not None]
    if failures:
        raise SweepFailed("sweeps failed:\n  " + "\n  ".join(failures))
