"""The predictor's inputs for the due targets of one frame, from the stored frames only: the per-step view of
``data/batch.py`` (history of T_h + 1 frames and lane segments in the target-centric frame of now), built for all
targets at once.

Context agents follow ``data/rollout.py``'s rule applied to the one step: agents measured in the history window
whose closest approach to the target in it (frames where both were measured) is within ``agent_radius``, nearest
first, at most ``max_agents - 1``: the rule ``data/batch.py`` applies to each offline step, so the live and offline
context agree at every step (tests/test_streaming.py). The one exception: a rollout whose agent pool
(``build_rollout``, ranked by the distances at all R steps) was cut at ``max_agents``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from retrospect.data.geometry import rotate, to_frame, wrap_angle
from retrospect.data.lanes import LaneSegments, nearest_segments
from retrospect.data.rollout import RolloutSpec
from retrospect.data.scenario import LANE_ATTRIBUTES
from retrospect.models.base import StepInputs
from retrospect.streaming.state import AgentTracks


@dataclass
class StepViews:
    """Inputs of N targets at one frame: ``inputs`` for the predictor, ``poses`` (N, 3) world (x, y, yaw) of each
    target's frame, ``context`` (N, A) slots of the agents in each row (target first, -1 = padding)."""

    inputs: StepInputs
    poses: np.ndarray
    context: np.ndarray


def context_agents(xy: np.ndarray, valid: np.ndarray, target: int, radius: float, limit: int) -> np.ndarray:
    """Indices of the agents (rows of xy (C, H, 2) / valid (C, H)) measured in the window and within ``radius`` of
    row ``target`` at some frame where both were measured, nearest first, at most ``limit``."""
    both = valid & valid[target][None]
    d = np.where(both, np.linalg.norm(xy - xy[target][None], axis=-1), np.inf).min(1)
    keep = np.flatnonzero(valid.any(1) & (d <= radius))
    keep = keep[keep != target]
    return keep[np.argsort(d[keep], kind="stable")][:limit]


def step_views(tracks: AgentTracks, slots: np.ndarray, now: int, spec: RolloutSpec, segments: LaneSegments) -> StepViews:
    """The predictor inputs of the agents in ``slots`` (N,) as targets at frame ``now`` (each measured at ``now``)."""
    cols = tracks.columns(now - spec.history, now)
    xy, valid = tracks.xy[:, cols], tracks.valid[:, cols]  # (C, H, 2), (C, H)
    yaw, vel = tracks.yaw[:, cols], tracks.vel[:, cols]
    n = len(slots)
    poses = np.concatenate([xy[slots, -1], yaw[slots, -1, None]], -1)  # (N, 3)
    chosen = [np.concatenate([[s], context_agents(xy, valid, s, spec.agent_radius, spec.max_agents - 1)]) for s in slots]
    a = max(len(c) for c in chosen)
    context = np.full((n, a), -1, np.int64)
    for i, c in enumerate(chosen):
        context[i, : len(c)] = c
    mask = context >= 0
    idx = np.where(mask, context, 0)

    # agents: every row in its target's frame (the feature layout of data.batch.step_views)
    pts = rotate(xy[idx] - poses[:, None, None, :2], poses[:, None, None, 2])  # = to_frame, one pose per row
    rel_yaw = wrap_angle(yaw[idx] - poses[:, None, None, 2])
    v = rotate(vel[idx], poses[:, None, None, 2])
    feat = np.concatenate([pts, np.cos(rel_yaw)[..., None], np.sin(rel_yaw)[..., None], v], -1)
    hist_valid = valid[idx] & mask[..., None]
    feat[~hist_valid] = 0.0

    # lanes: the nearest segments around each target, in its frame
    picked = [nearest_segments(segments, poses[i, :2], spec.lane_radius, spec.max_lanes) for i in range(n)]
    l = max([1] + [len(p) for p in picked])
    lanes = np.zeros((n, l, spec.lane_points, 2), np.float32)
    lane_attr = np.zeros((n, l, len(LANE_ATTRIBUTES)), np.float32)
    lane_valid = np.zeros((n, l), bool)
    for i, p in enumerate(picked):
        if len(p):
            lanes[i, : len(p)] = to_frame(segments.points[p].astype(np.float64), poses[i])
            lane_attr[i, : len(p)] = segments.attributes[p]
            lane_valid[i, : len(p)] = True

    f = spec.future
    inputs = StepInputs(
        agent_history=torch.from_numpy(feat.astype(np.float32)),
        agent_history_valid=torch.from_numpy(hist_valid),
        agent_type=torch.from_numpy(np.where(mask, tracks.types[idx], 0)),
        agent_size=torch.from_numpy(np.where(mask[..., None], tracks.sizes[idx], 0).astype(np.float32)),
        agent_mask=torch.from_numpy(mask),
        lanes=torch.from_numpy(lanes),
        lane_attributes=torch.from_numpy(lane_attr),
        lane_valid=torch.from_numpy(lane_valid),
        target_future=torch.zeros(n, f, 2),  # never read by a predictor's forward; nothing of the future exists here
        target_future_valid=torch.zeros(n, f, dtype=torch.bool),
    )
    return StepViews(inputs, poses, context)
