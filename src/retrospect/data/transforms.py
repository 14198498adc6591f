"""Sample transforms applied at load time."""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from retrospect.data.rollout import RolloutSample


@dataclasses.dataclass(frozen=True)
class AgentDropout:
    """Out-of-distribution evaluation (paper, Sec. IV-4): drop a fraction ``p`` of the non-target agents.

    The same agents vanish in every rollout step (they are removed from the shared tracks), as a perception
    system that never detects them. The draw depends only on (seed, sample id), so it is reproducible and
    independent of loader order. The count is ``floor(p*n)`` plus one more with probability ``frac(p*n)``, so the
    expected fraction is exactly ``p`` even for scenes with few agents.
    """

    p: float
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.p <= 1.0:
            raise ValueError(f"AgentDropout: p must lie in [0, 1], got {self.p}")

    def dropped(self, sample: RolloutSample) -> np.ndarray:
        """Indices (into the sample's agents, never 0 = target) that are dropped."""
        n = sample.num_agents - 1
        if n <= 0 or self.p == 0.0:
            return np.zeros(0, np.int64)
        rng = np.random.default_rng([self.seed, zlib.crc32(sample.source_id.encode())])
        expected = self.p * n
        count = int(np.floor(expected)) + int(rng.random() < expected - np.floor(expected))
        return 1 + np.sort(rng.choice(n, size=count, replace=False))

    def __call__(self, sample: RolloutSample) -> RolloutSample:
        drop = self.dropped(sample)
        if len(drop) == 0:
            return sample
        keep = np.setdiff1d(np.arange(sample.num_agents), drop)
        return dataclasses.replace(
            sample,
            tracks=sample.tracks[keep],
            valid=sample.valid[keep],
            sizes=sample.sizes[keep],
            types=sample.types[keep],
        )
