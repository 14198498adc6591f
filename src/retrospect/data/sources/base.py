"""What a scenario source is: something that yields rollout samples for a split, reproducibly."""

from __future__ import annotations

from typing import Iterator, Protocol

from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec


class ScenarioSource(Protocol):
    """A data set adapter or simulator.

    ``rollouts`` must be deterministic for a given (split, spec, seed); everything dropped by policy is counted in
    ``discards`` by reason; bad input raises a ``DataSourceError`` naming file/row/key unless a skip policy says
    otherwise (then it is counted too). ``fingerprint`` returns what, besides the spec, determines the output
    (paths, file sizes and mtimes, generator settings): it keys the cache.
    """

    splits: tuple[str, ...]

    def rollouts(self, split: str, spec: RolloutSpec, discards: DiscardCounter, seed: int) -> Iterator[RolloutSample]:
        ...

    def fingerprint(self) -> dict:
        ...
