"""Lane centerlines -> fixed-length polyline segments (LAformer style: resample, then cut into P-point pieces)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retrospect.data.scenario import LANE_ATTRIBUTES, LaneMap


@dataclass(frozen=True)
class LaneSegments:
    """All segments of a lane map. points (N, P, 2) world metres; attributes (N, 3); lane (N,) source lane index."""

    points: np.ndarray
    attributes: np.ndarray
    lane: np.ndarray
    centers: np.ndarray | None = None  # (N, 2) bounding-box centre of each segment, for a cheap pre-filter
    extents: np.ndarray | None = None  # (N,) largest distance of a segment point from its centre

    def __len__(self) -> int:
        return self.points.shape[0]


def resample_polyline(line: np.ndarray, spacing: float) -> np.ndarray:
    """Points along ``line`` every ``spacing`` metres (both ends kept)."""
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-6])
    line, seg = line[keep], seg[keep[1:]]
    if len(line) < 2:
        return np.repeat(line[:1], 2, axis=0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(s[-1] / spacing)), 1) + 1
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, line[:, 0]), np.interp(q, s, line[:, 1])], axis=-1)


def segment_lanes(lanes: LaneMap, points_per_segment: int, spacing: float) -> LaneSegments:
    """Cut every centerline into segments of ``points_per_segment`` points ``spacing`` metres apart.

    Consecutive segments share their end point; the last one is padded by repeating its final point.
    """
    p = points_per_segment
    pts, attrs, idx = [], [], []
    for i, line in enumerate(lanes.centerlines):
        r = resample_polyline(np.asarray(line, np.float64), spacing)
        n_seg = max(int(np.ceil((len(r) - 1) / (p - 1))), 1)
        need = n_seg * (p - 1) + 1
        if len(r) < need:
            r = np.concatenate([r, np.repeat(r[-1:], need - len(r), axis=0)])
        starts = np.arange(n_seg) * (p - 1)
        pts.append(r[starts[:, None] + np.arange(p)[None, :]])
        attrs.append(np.repeat(lanes.attributes[i : i + 1], n_seg, axis=0))
        idx.append(np.full(n_seg, i, np.int32))
    if not pts:
        return LaneSegments(
            np.zeros((0, p, 2), np.float32), np.zeros((0, len(LANE_ATTRIBUTES)), np.float32), np.zeros(0, np.int32)
        )
    points = np.concatenate(pts).astype(np.float32)
    centers = 0.5 * (points.min(1) + points.max(1))
    extents = np.linalg.norm(points - centers[:, None], axis=-1).max(1)
    return LaneSegments(points, np.concatenate(attrs).astype(np.float32), np.concatenate(idx), centers, extents)


def nearest_segments(segments: LaneSegments, center: np.ndarray, radius: float, limit: int) -> np.ndarray:
    """Indices of at most ``limit`` segments with a point within ``radius`` of ``center``, nearest first."""
    if len(segments) == 0:
        return np.zeros(0, np.int64)
    candidates = np.arange(len(segments))
    if segments.centers is not None:  # drop segments whose bounding circle lies entirely outside the radius
        candidates = np.flatnonzero(np.linalg.norm(segments.centers - center, axis=-1) - segments.extents <= radius)
    d = np.linalg.norm(segments.points[candidates] - center[None, None, :], axis=-1).min(axis=1)
    inside = d <= radius
    return candidates[inside][np.argsort(d[inside], kind="stable")][:limit]
