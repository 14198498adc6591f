"""SE(2) frames: poses are (x, y, yaw); a frame's transform maps world points into it."""

from __future__ import annotations

import numpy as np
import torch


def wrap_angle(a):
    """Wrap angles to [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def se2_matrix(pose: np.ndarray) -> np.ndarray:
    """Homogeneous 3x3 matrix of the frame at ``pose`` (..., 3) -> (..., 3, 3): frame coords -> world."""
    x, y, yaw = pose[..., 0], pose[..., 1], pose[..., 2]
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.zeros(pose.shape[:-1] + (3, 3), dtype=np.float64)
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = c, -s, x
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = s, c, y
    m[..., 2, 2] = 1.0
    return m


def to_frame(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World points (..., 2) into the frame at ``pose`` (3,): origin at (x, y), x-axis along yaw."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = points - pose[:2]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def rotate(vectors: np.ndarray, yaw: float) -> np.ndarray:
    """Rotate vectors (..., 2) by -yaw (world vector -> frame vector)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * vectors[..., 0] + s * vectors[..., 1], -s * vectors[..., 0] + c * vectors[..., 1]], -1)


def relative_transforms(poses: np.ndarray) -> np.ndarray:
    """For poses (R, 3) return T (R, R, 3, 3) with T[i, j] mapping frame-j coords into frame i."""
    m = se2_matrix(poses)
    inv = np.linalg.inv(m)
    return np.einsum("iab,jbc->ijac", inv, m)


def apply_transform(points: torch.Tensor, transform: torch.Tensor) -> torch.Tensor:
    """Apply homogeneous 3x3 transforms (..., 3, 3) to points (..., N, 2); leading dims broadcast."""
    rot = transform[..., :2, :2]
    trans = transform[..., :2, 2]
    return torch.einsum("...ab,...nb->...na", rot, points) + trans.unsqueeze(-2)
