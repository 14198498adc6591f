"""Closed-loop rollout samples: R consecutive prediction samples of one target, ``stride`` steps apart.

A ``RolloutSample`` stores one scenario compactly in the *rollout frame* (the target's pose at the current time of
rollout step 0). Per-step views (history and future in each step's own target-centric frame) are cut from it at
collate time, so a step's history can never contain anything after that step's current time.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any, Iterator

import numpy as np

from retrospect.config.bounds import ranged, required
from retrospect.config.options import config_of
from retrospect.data.geometry import rotate, to_frame, wrap_angle
from retrospect.data.lanes import LaneSegments, nearest_segments, segment_lanes
from retrospect.data.scenario import Recording, Scenario
from retrospect.errors import SampleIdError


def sample_id(scenario_id: str, start: int) -> str:
    """A rollout sample's id: its scenario's (``<recording>/<agent>``) and the frame its first step starts at."""
    return f"{scenario_id}@{start}"


def split_sample_id(sample: str) -> tuple[str, int]:
    """The scenario id and start frame that ``sample_id`` joined (what the tables group a sample's agent by)."""
    scenario, at, start = sample.rpartition("@")
    if not at or not start.isdigit():
        raise SampleIdError(f"sample id {sample!r} is not <scenario>@<start frame>: was its file written by other code?")
    return scenario, int(start)


#: Per-timestep columns of ``RolloutSample.tracks``.
TRACK_FEATURES = ("x", "y", "yaw", "vx", "vy")


@dataclass
class RolloutSpec:
    """Timing and cropping of rollout samples (all counts in timesteps of the source's grid).

    Declared once: ``DataConfig`` (the ``data`` node) extends it, so these are also the ``data.*`` options, with
    their ranges; ``RolloutSpec.of(data)`` takes them back out of a data config. Treated as a value: never mutated
    (``dataclasses.replace`` makes a changed copy)."""

    history: int = required(ge=1)  # T_h: past steps before the current one (each sample has T_h + 1 history points)
    future: int = required(ge=1)  # T_f
    steps: int = required(ge=1)  # R
    stride: int = ranged(1, ge=1)
    agent_radius: float = ranged(50.0, gt=0)
    max_agents: int = ranged(32, ge=1)
    lane_radius: float = ranged(50.0, gt=0)
    max_lanes: int = ranged(80, ge=1)
    lane_points: int = ranged(5, ge=2)
    lane_spacing: float = ranged(2.0, gt=0)

    @classmethod
    def of(cls, data: Any) -> "RolloutSpec":
        """The spec of a data config: a ``DataConfig``, an OmegaConf node or a plain dict (a checkpoint's
        ``data_config``); keys it lacks keep their defaults."""
        return config_of(cls, data)

    @property
    def window(self) -> int:
        """Timesteps one rollout covers: first history point to the last step's final future point."""
        return self.history + (self.steps - 1) * self.stride + 1 + self.future

    def current_index(self, step: int) -> int:
        return self.history + step * self.stride


@dataclass(frozen=True)
class RolloutSample:
    """One scenario's rollout, compact. A agents (target first), W = spec.window, Lp pooled lane segments.

    tracks (A, W, 5) float32 ``TRACK_FEATURES`` in the rollout frame; valid (A, W) bool; sizes (A, 2) float32;
    types (A,) int8; segments (Lp, P, 2) float32 rollout frame; segment_attributes (Lp, 3) float32;
    step_segments (R, max_lanes) int32 indices into ``segments`` (-1 = none), nearest first;
    poses (R, 3) float32 target pose (x, y, yaw) at each step's current time, rollout frame;
    origin (3,) float64 the rollout frame's pose in world coordinates.
    """

    source_id: str
    tracks: np.ndarray
    valid: np.ndarray
    sizes: np.ndarray
    types: np.ndarray
    segments: np.ndarray
    segment_attributes: np.ndarray
    step_segments: np.ndarray
    poses: np.ndarray
    origin: np.ndarray

    @property
    def num_agents(self) -> int:
        return self.tracks.shape[0]


class DiscardCounter(Counter):
    """Counts scenarios dropped by policy, by reason."""

    def report(self) -> str:
        return ", ".join(f"{k}: {v}" for k, v in sorted(self.items())) or "none"


def build_rollout(
    scenario: Scenario, spec: RolloutSpec, segments: LaneSegments | None = None, start: int = 0
) -> RolloutSample | str:
    """Build the rollout that starts at timestep ``start`` of ``scenario``; returns a discard reason on failure.

    Reasons: ``too_short`` (fewer than spec.window steps) and ``target_not_tracked`` (the target is missing at a
    current step or in a future point of any rollout step).
    """
    w = spec.window
    if scenario.num_steps - start < w:
        return "too_short"
    sl = slice(start, start + w)
    valid = scenario.valid[:, sl]
    if not valid[scenario.target, spec.history :].all():
        return "target_not_tracked"
    if segments is None:
        segments = segment_lanes(scenario.lanes, spec.lane_points, spec.lane_spacing)

    pos, yaw, vel = scenario.positions[:, sl], scenario.headings[:, sl], scenario.velocities[:, sl]
    t = scenario.target
    cur = [spec.current_index(r) for r in range(spec.steps)]
    origin = np.array([*pos[t, cur[0]], yaw[t, cur[0]]], np.float64)

    # Agents: valid somewhere in a history window and within the radius of the target at some current step.
    hist_mask = np.zeros(w, bool)
    for c in cur:
        hist_mask[c - spec.history : c + 1] = True
    seen = (valid & hist_mask[None]).any(1)
    dist = np.full(scenario.num_agents, np.inf)
    for c in cur:
        d = np.linalg.norm(pos[:, c] - pos[t, c][None], axis=-1)
        dist = np.minimum(dist, np.where(valid[:, c], d, np.inf))
    # Agents seen only in early history (no valid current step) are ranked by their closest approach in history.
    both = valid & hist_mask[None] & valid[t][None]  # only steps where the target itself was observed
    d_any = np.where(both, np.linalg.norm(pos - pos[t][None], axis=-1), np.inf).min(1)
    dist = np.minimum(dist, d_any)
    candidates = np.flatnonzero(seen & (dist <= spec.agent_radius))
    candidates = candidates[candidates != t]
    candidates = candidates[np.argsort(dist[candidates], kind="stable")][: spec.max_agents - 1]
    keep = np.concatenate([[t], candidates])

    xy = to_frame(pos[keep].astype(np.float64), origin)
    tracks = np.concatenate(
        [xy, wrap_angle(yaw[keep] - origin[2])[..., None], rotate(vel[keep].astype(np.float64), origin[2])], -1
    )
    v = valid[keep]
    tracks[~v] = 0.0

    # Lanes: per step the nearest segments around the target, pooled over steps.
    per_step = [nearest_segments(segments, pos[t, c], spec.lane_radius, spec.max_lanes) for c in cur]
    pool = np.unique(np.concatenate(per_step)) if per_step else np.zeros(0, np.int64)
    remap = {int(g): i for i, g in enumerate(pool)}
    step_segments = np.full((spec.steps, spec.max_lanes), -1, np.int32)
    for r, idx in enumerate(per_step):
        step_segments[r, : len(idx)] = [remap[int(g)] for g in idx]
    seg_pts = to_frame(segments.points[pool].astype(np.float64), origin) if len(pool) else np.zeros(
        (0, spec.lane_points, 2)
    )

    poses = np.stack([tracks[0, c, :3] for c in cur]).astype(np.float32)
    return RolloutSample(
        source_id=sample_id(scenario.source_id, start),
        tracks=tracks.astype(np.float32),
        valid=v,
        sizes=scenario.sizes[keep].astype(np.float32),
        types=scenario.types[keep].astype(np.int8),
        segments=seg_pts.astype(np.float32),
        segment_attributes=segments.attributes[pool].astype(np.float32),
        step_segments=step_segments,
        poses=poses,
        origin=origin,
    )


def cut_rollouts(
    recording: Recording,
    spec: RolloutSpec,
    discards: DiscardCounter,
    hop: int | None = None,
    targets: list[int] | None = None,
    min_target_displacement: float = 0.0,
) -> Iterator[RolloutSample]:
    """Cut every rollout of a continuous recording: each candidate target, windows every ``hop`` steps.

    Windows start where the target's track starts, so partial windows at the end of a track are counted as
    ``target_not_tracked``. Targets that move less than ``min_target_displacement`` over a window are counted as
    ``target_stationary``.
    """
    hop = hop or spec.window
    segments = segment_lanes(recording.lanes, spec.lane_points, spec.lane_spacing)
    w = spec.window
    for a in targets if targets is not None else range(recording.num_agents):
        idx = np.flatnonzero(recording.valid[a])
        if len(idx) == 0:
            continue
        first, last = idx[0], idx[-1]
        if last - first + 1 < w:
            discards["track_shorter_than_window"] += 1
            continue
        for start in range(first, last - w + 2, hop):
            sc = Scenario(**{**recording.__dict__, "target": a, "source_id": f"{recording.source_id}/{recording.agent_ids[a]}"})
            p = recording.positions[a, start + spec.history : start + w]
            if min_target_displacement > 0 and np.linalg.norm(p[-1] - p[0]) < min_target_displacement:
                discards["target_stationary"] += 1
                continue
            result = build_rollout(sc, spec, segments, start)
            if isinstance(result, str):
                discards[result] += 1
            else:
                yield result
