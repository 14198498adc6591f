"""The rollouts a submission predicts from: the last rollout step's current time is the benchmark's observation end.

Argoverse 1 and 2 (``observed_rollouts``): each checked recording of the split is cut at the benchmark's last
observed frame (AV2 timestep 49, AV1 t0 + 1.9 s), so nothing after it is read, and test sets, which hold only the
observed part, work like val. The rollout ends there: its R steps lie ``stride`` frames apart before it, the first
step's history T_h frames before that (frames before the recording's start are padded as unobserved). Every step
needs its future for ``build_rollout``: the target's points after the observation end are a placeholder (its last
observed pose held, marked valid) that nothing reads: the predictor sees histories only, and the error buffer of a
step only the points measured by that step's current time, which for the last step is the observation end
(tests/test_submission.py checks the predictions equal those on the val rollouts with the real futures).

nuScenes: the source's own rollouts with ``token_step=last`` (the challenge token is the last step's current sample).
The source also needs the target's annotated future; the devkit's challenge splits (train, train_val, val) have it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np

from retrospect.data.lanes import segment_lanes
from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec, build_rollout
from retrospect.data.scenario import Recording, Scenario
from retrospect.errors import SubmissionError
from retrospect.submission.benchmarks import Benchmark


def observed_points(spec: RolloutSpec) -> int:
    """Frames from the first step's first history point to the last step's current time."""
    return spec.history + (spec.steps - 1) * spec.stride + 1


def submission_rollouts(source: Any, benchmark: Benchmark, split: str, spec: RolloutSpec,
                        discards: DiscardCounter) -> Iterator[RolloutSample]:  # fmt: skip
    if benchmark.observed_end is None:  # nuScenes: the token is the last step's current sample
        if getattr(source, "token_step", "last") != "last":
            raise SubmissionError("data.source.token_step=first puts the challenge token at the first rollout step; "
                                  "a submission predicts at the token from the last step: set token_step=last")  # fmt: skip
        yield from source.rollouts(split, spec, discards, 0)
        return
    yield from observed_rollouts(source, benchmark, split, spec, discards)


def observed_rollouts(source: Any, benchmark: Benchmark, split: str, spec: RolloutSpec,
                      discards: DiscardCounter) -> Iterator[RolloutSample]:  # fmt: skip
    """Each target's rollout ending at the observation end, from the observed frames alone (module docstring)."""
    end = benchmark.observed_end_column(source)
    # the recording a source loads: up to the observation end (AV1 cuts its grid to this window; AV2 reads all)
    load_spec = dataclasses.replace(spec, history=end, future=0, steps=1, stride=1)
    for _, recording, targets in source.checked_items(split, discards, load_spec):
        if recording.num_steps <= end:
            discards["shorter_than_observation"] += 1
            continue
        observed = cut_at(recording, end, observed_points(spec), spec.future)
        segments = segment_lanes(observed.lanes, spec.lane_points, spec.lane_spacing)
        for t in targets:
            scenario = Scenario(**{**held_future(observed, t, spec.future).__dict__,
                                   "source_id": f"{recording.source_id}/{recording.agent_ids[t]}", "target": t})  # fmt: skip
            result = build_rollout(scenario, spec, segments, start=0)
            if isinstance(result, str):
                discards[result] += 1
            else:
                yield result


def cut_at(recording: Recording, end: int, points: int, future: int) -> Recording:
    """Columns ``end - points + 1 .. end`` of ``recording`` (unobserved padding before its start), then ``future``
    unobserved columns."""
    lo = end - points + 1
    before, after = max(-lo, 0), future

    def window(a: np.ndarray) -> np.ndarray:
        part = a[:, max(lo, 0): end + 1]
        return np.pad(part, [(0, 0), (before, after)] + [(0, 0)] * (a.ndim - 2))

    return dataclasses.replace(recording, positions=window(recording.positions), headings=window(recording.headings),
                               velocities=window(recording.velocities), valid=window(recording.valid))  # fmt: skip


def held_future(recording: Recording, target: int, future: int) -> Recording:
    """The target's last ``future`` columns filled with its pose at the column before (speed 0) and marked valid:
    a placeholder that lets ``build_rollout`` cut the steps; no model input reads it (module docstring)."""
    last = recording.num_steps - future - 1
    positions, headings = recording.positions.copy(), recording.headings.copy()
    velocities, valid = recording.velocities.copy(), recording.valid.copy()
    positions[target, last + 1:] = positions[target, last]
    headings[target, last + 1:] = headings[target, last]
    velocities[target, last + 1:] = 0.0
    valid[target, last + 1:] = valid[target, last]  # an untracked target stays untracked (discarded by build_rollout)
    return dataclasses.replace(recording, positions=positions, headings=headings, velocities=velocities, valid=valid)
