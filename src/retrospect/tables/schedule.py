"""Runs the sweeps of a profile as a dependency graph: each sweep starts as soon as the sweeps it takes its
predictor or runs from (its ``of``) have finished, and the jobs of all started sweeps share ``parallel`` slots.

So on 2 cores the SUMO chain (converge -> main -> blank, ...) trains beside the Argoverse-like and INTERACTION
chains instead of leaving a core idle while a sweep of one job runs. Jobs are taken in the profile's order where
several wait for a slot. A failed sweep stops only the sweeps that depend on it; the others finish, then the
failures are raised together.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from retrospect.errors import RetrospectError
from retrospect.tables.plan import Job

log = logging.getLogger("retrospect.tables")


class SweepFailed(RetrospectError, RuntimeError):
    """One or more sweeps failed (their logs are named); the sweeps that did not depend on them have finished."""


def dependencies(sweeps: dict[str, dict]) -> dict[str, list[str]]:
    """Per sweep, the sweeps of this plan it depends on (its ``of``); one outside the plan must have run before."""
    deps = {}
    for name, spec in sweeps.items():
        of = spec.get("of")
        of = [of] if isinstance(of, str) else list(of or [])
        earlier = list(sweeps)[: list(sweeps).index(name)]
        later = [d for d in of if d in sweeps and d not in earlier]
        if later:
            raise SweepFailed(f"sweep '{name}' depends on {later}, which come after it in profile.experiments; "
                              f"list them before '{name}'")  # fmt: skip
        deps[name] = [d for d in of if d in sweeps]
    return deps


def run_sweeps(sweeps: dict[str, dict], plan: Callable[[str], list[Job]], run_job: Callable[[Job], Path],
               publish: Callable[[Path], object], parallel: int) -> None:
    """Plan each sweep once its dependencies are done, run its jobs on the shared slots, publish each finished run."""
    deps = dependencies(sweeps)
    with ThreadPoolExecutor(max_workers=max(1, parallel)) as slots, ThreadPoolExecutor(max_workers=len(sweeps) or 1) as chains:
        done: dict[str, Future] = {}

        def sweep(name: str) -> None:
            for dep in deps[name]:
                if done[dep].exception() is not None:
                    raise SweepFailed(f"sweep '{name}' not run: sweep '{dep}' it depends on failed")
            jobs = plan(name)
            log.info("sweep %s: %d jobs", name, len(jobs))
            errors = []
            for job, future in [(job, slots.submit(run_job, job)) for job in jobs]:  # in order, on free slots
                try:
                    publish(future.result())
                except Exception as err:  # the sweep's other jobs still run and publish
                    errors.append(f"{job.into}/{job.name}: {err}")
            if errors:
                raise SweepFailed("; ".join(errors))

        for name in sweeps:  # dependencies come earlier, so their futures exist
            done[name] = chains.submit(sweep, name)
        failures = [f"{name}: {err}" for name, f in done.items() if (err := f.exception()) is not None]
    if failures:
        raise SweepFailed("sweeps failed:\n  " + "\n  ".join(failures))
