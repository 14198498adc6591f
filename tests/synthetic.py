"""A test double of a scenario source: synthetic recordings (conftest.make_recording), no simulator needed."""

from __future__ import annotations

from typing import Iterator

from conftest import make_recording
from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec, cut_rollouts


class SyntheticSource:
    splits = ("train", "val")

    def __init__(self, recordings: int = 4, agents: int = 8, steps: int = 60, dt: float = 0.5):
        self.recordings, self.agents, self.steps, self.dt = recordings, agents, steps, dt

    def rollouts(self, split: str, spec: RolloutSpec, discards: DiscardCounter, seed: int) -> Iterator[RolloutSample]:
        offset = 0 if split == "train" else 1000
        for i in range(self.recordings):
            rec = make_recording(self.agents, self.steps, self.dt, seed=seed + offset + i)
            yield from cut_rollouts(rec, spec, discards, hop=4)

    def fingerprint(self) -> dict:
        return {"synthetic": [self.recordings, self.agents, self.steps, self.dt]}
