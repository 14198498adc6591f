"""Sample transforms applied at load time."""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Iterable
from typing import Any

import numpy as np

from retrospect.config.bounds import ranged
from retrospect.config.options import config_of
from retrospect.data.rollout import RolloutSample

SELECTIONS = ("random", "nearest", "leader")
#: A leader drives ahead of the target within this lateral offset (m) and this distance (m), in the target's frame.
LEADER_LATERAL, LEADER_RANGE = 2.0, 60.0


def closest_approach(sample: RolloutSample) -> np.ndarray:
    """(A-1,) each non-target agent's smallest distance to the target over the frames where both are tracked
    (inf if never at the same time)."""
    xy = sample.tracks[..., :2]
    both = sample.valid[1:] & sample.valid[:1]
    dist = np.linalg.norm(xy[1:] - xy[:1], axis=-1)
    return np.where(both, dist, np.inf).min(axis=1, initial=np.inf)


def leaders(sample: RolloutSample) -> np.ndarray:
    """Indices (into the non-target agents, 0-based) of every agent that is at some frame the target's leader: the
    nearest one ahead of it within LEADER_LATERAL of its heading line, up to LEADER_RANGE."""
    xy, yaw = sample.tracks[..., :2], sample.tracks[0, :, 2]
    rel = xy[1:] - xy[:1]  # (A-1, W, 2) in the rollout frame
    cos, sin = np.cos(yaw), np.sin(yaw)
    ahead = rel[..., 0] * cos + rel[..., 1] * sin  # along the target's heading at each frame
    lateral = -rel[..., 0] * sin + rel[..., 1] * cos
    candidate = sample.valid[1:] & sample.valid[:1] & (ahead > 0) & (ahead < LEADER_RANGE) & (np.abs(lateral) < LEADER_LATERAL)
    if not candidate.any():
        return np.zeros(0, np.int64)
    dist = np.where(candidate, ahead, np.inf)
    frames = candidate.any(0)
    return np.unique(dist[:, frames].argmin(0))


@dataclasses.dataclass
class AgentDropoutConfig:
    """The options of the OOD agent dropout, declared once: the ``data`` node (``DataConfig``) and the ``eval`` node
    (``EvalConfig``) extend it. An evaluation's (``eval=ood``, ``eval.agent_dropout=0.1``) replaces the data's
    (``train.build_datamodule``); a checkpoint's stored data config holds them under the same names."""

    agent_dropout: float = ranged(0.0, ge=0, le=1)  # fraction of the non-target agents dropped (val/test only)
    agent_dropout_seed: int = 0
    # which agents: random (paper) | nearest (those closest to the target) | leader (see AgentDropout)
    agent_dropout_select: str = ranged("random", choices=SELECTIONS)


@dataclasses.dataclass(frozen=True)
class AgentDropout:
    """Out-of-distribution evaluation (paper, Sec. IV-4): drop a fraction ``p`` of the non-target agents.

    The same agents vanish in every rollout step (they are removed from the shared tracks), as a perception
    system that never detects them. The draw depends only on (seed, sample id), so it is reproducible and
    independent of loader order. The count is ``floor(p*n)`` plus one more with probability ``frac(p*n)``, so the
    expected fraction is exactly ``p`` even for scenes with few agents.

    ``select="random"`` picks which agents uniformly (the paper's setting); ``select="nearest"`` drops the agents
    that come closest to the target during the rollout (a perception failure that hides the relevant vehicles,
    e.g. the leader: a random 10 % of a large scene mostly removes vehicles that never interact with the target);
    ``select="leader"`` drops, in a fraction ``p`` of the scenarios, every agent that leads the target at some frame
    (the car-following interaction a predictor should use: ``p=1`` measures how much it does).
    """

    p: float
    seed: int = 0
    select: str = "random"

    @classmethod
    def of(cls, options: Any) -> "AgentDropout":
        """The dropout that a node with the ``AgentDropoutConfig`` options (a data config, the ``eval`` node) sets."""
        config = config_of(AgentDropoutConfig, options)
        return cls(config.agent_dropout, config.agent_dropout_seed, config.agent_dropout_select)

    def __post_init__(self) -> None:
        if not 0.0 <= self.p <= 1.0:
            raise ValueError(f"AgentDropout: p must lie in [0, 1], got {self.p}")
        if self.select not in SELECTIONS:
            raise ValueError(f"AgentDropout: select must be one of {SELECTIONS}, got {self.select!r}")

    def dropped(self, sample: RolloutSample) -> np.ndarray:
        """Indices (into the sample's agents, never 0 = target) that are dropped."""
        n = sample.num_agents - 1
        if n <= 0 or self.p == 0.0:
            return np.zeros(0, np.int64)
        rng = np.random.default_rng([self.seed, zlib.crc32(sample.source_id.encode())])
        if self.select == "leader":
            return 1 + leaders(sample) if rng.random() < self.p else np.zeros(0, np.int64)
        expected = self.p * n
        count = int(np.floor(expected)) + int(rng.random() < expected - np.floor(expected))
        if self.select == "nearest":
            return 1 + np.sort(np.argsort(closest_approach(sample), kind="stable")[:count])
        return 1 + np.sort(rng.choice(n, size=count, replace=False))

    def missed(self, samples: Iterable[RolloutSample]) -> dict[str, int]:
        """What the dropout misses over ``samples``: their non-target agents, how many of those it drops, and in how
        many rollouts any (an evaluation reports it, so that a shift that misses nothing shows as such)."""
        counts = {"rollouts": 0, "rollouts_missing_agents": 0, "agents": 0, "agents_missed": 0}
        for sample in samples:
            dropped = len(self.dropped(sample))
            counts["rollouts"] += 1
            counts["rollouts_missing_agents"] += dropped > 0
            counts["agents"] += sample.num_agents - 1
            counts["agents_missed"] += dropped
        return counts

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
