"""nuScenes scenes as arrays: every annotated agent of a scene on its 2 Hz sample grid (positions, yaw from the
quaternion, causal velocities, sizes, types), read through the devkit's ``PredictHelper``."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retrospect.data.scenario import AgentType
from retrospect.data.sources.bad_input import BadPolicy
from retrospect.data.sources.kinematics import MAX_VELOCITY_GAP, causal_velocity, coordinate_problem
from retrospect.errors import BadRecordError


def category_type(name: str) -> AgentType | None | str:
    """nuScenes category -> AgentType, ``None`` for static objects, ``"unknown"`` otherwise."""
    if name in ("vehicle.bicycle", "vehicle.motorcycle"):
        return AgentType.CYCLIST
    if name.startswith("vehicle."):
        return AgentType.VEHICLE
    if name.startswith("human.pedestrian"):
        return AgentType.PEDESTRIAN
    if name.startswith("animal"):
        return AgentType.OTHER
    if name.startswith(("movable_object.", "static_object.")):
        return None
    return "unknown"


def quaternion_yaw(q: np.ndarray) -> np.ndarray:
    """Yaw of quaternions (..., 4) [w, x, y, z]: same as ``nuscenes.eval.common.utils.quaternion_yaw`` (the heading
    of the rotated x-axis), vectorised."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))



@dataclass
class SceneTable:
    """All annotated agents of one scene on its sample grid (A instances, T samples)."""

    samples: list[str]
    times: np.ndarray  # (T,) s
    index: dict[str, int]  # sample token -> column
    instances: list[str]  # (A,)
    row: dict[str, int]
    positions: np.ndarray  # (A, T, 2)
    headings: np.ndarray  # (A, T)
    velocities: np.ndarray  # (A, T, 2)
    valid: np.ndarray  # (A, T)
    sizes: np.ndarray  # (A, 2) length, width
    types: np.ndarray  # (A,)
    bad: set[str] = field(default_factory=set)  # instances dropped by the skip policy
    location: str = ""


@dataclass(frozen=True)
class SceneTokens:
    """One item of a split: a scene and its challenge tokens, in the split's order."""

    scene: str
    tokens: tuple[str, ...]



@dataclass
class SceneReader:
    """Builds scene tables with the loaded devkit (``nusc``, ``helper``) and the source's settings; ``stats`` is
    the source's counter."""

    nusc: Any
    helper: Any
    annotation_file: Path  # named in messages
    static_objects: bool
    max_abs_coordinate: float
    stats: Counter

    def table(self, scene_token: str, bad: BadPolicy) -> SceneTable:
        """All annotated agents of one scene on its sample grid; bad annotations drop their instance (``bad``)."""
        nusc, helper = self.nusc, self.helper
        scene = nusc.get("scene", scene_token)
        samples, s = [], scene["first_sample_token"]
        while s:
            samples.append(s)
            s = nusc.get("sample", s)["next"]
        times = np.array([nusc.get("sample", s)["timestamp"] for s in samples], np.float64) * 1e-6
        location = nusc.get("log", scene["log_token"])["location"]
        t = len(samples)
        rows: dict[str, int] = {}
        recs: list[dict[int, dict]] = []
        types: list[int] = []
        bad_instances: set[str] = set()
        ann_file = self.annotation_file
        for col, sample in enumerate(samples):
            for ann in helper.get_annotations_for_sample(sample):
                inst = ann["instance_token"]
                if inst in bad_instances:
                    continue
                kind = category_type(ann.get("category_name", ""))
                if kind is None and not self.static_objects:
                    self.stats["static_object_annotations"] += 1
                    continue
                if kind == "unknown":
                    bad(BadRecordError(
                        f"{ann_file}: annotation {ann['token']} (instance {inst}) has category "
                        f"{ann.get('category_name')!r}, not a nuScenes category; fix the category table or set "
                        "data.source.on_bad_input=skip"), "unknown_category")
                    bad_instances.add(inst)
                    continue
                problem = self.annotation_problem(ann)
                if problem:
                    bad(BadRecordError(f"{ann_file}: annotation {ann['token']} (instance {inst}): {problem}"),
                        problem.split(" ")[0])
                    bad_instances.add(inst)
                    continue
                if inst not in rows:
                    rows[inst] = len(recs)
                    recs.append({})
                    types.append(int(AgentType.OTHER if kind is None else kind))
                recs[rows[inst]][col] = ann
        keep = [i for i in rows if i not in bad_instances]
        a = len(keep)
        pos = np.zeros((a, t, 2))
        yaw = np.zeros((a, t))
        valid = np.zeros((a, t), bool)
        sizes = np.zeros((a, 2), np.float32)
        for r, inst in enumerate(keep):
            for col, ann in recs[rows[inst]].items():
                pos[r, col] = ann["translation"][:2]
                yaw[r, col] = quaternion_yaw(np.asarray(ann["rotation"], np.float64))
                valid[r, col] = True
            first = recs[rows[inst]][min(recs[rows[inst]])]
            sizes[r] = (first["size"][1], first["size"][0])  # size is (w, l, h)
        vel, known = causal_velocity(pos, valid, times, MAX_VELOCITY_GAP)
        self.stats["velocity_unavailable"] += int((valid & ~known).sum())  # first annotations, gaps > 1.5 s: 0
        return SceneTable(
            samples=samples, times=times, index={s: i for i, s in enumerate(samples)}, instances=keep,
            row={inst: r for r, inst in enumerate(keep)}, positions=pos, headings=yaw, velocities=vel, valid=valid,
            sizes=sizes, types=np.asarray([types[rows[i]] for i in keep], np.int64), bad=bad_instances,
            location=location,
        )

    def annotation_problem(self, ann: dict) -> str | None:
        try:
            xy = np.asarray(ann["translation"], np.float64)[:2]
            q = np.asarray(ann["rotation"], np.float64)
            size = np.asarray(ann["size"], np.float64)
        except KeyError as e:
            return f"missing_key {e.args[0]!r}"
        except (TypeError, ValueError) as e:
            return f"not_numeric ({e})"
        if xy.shape != (2,) or q.shape != (4,) or size.shape != (3,):
            return f"bad_shape translation {xy.shape}, rotation {q.shape}, size {size.shape}"
        problem = coordinate_problem(xy, self.max_abs_coordinate)
        if problem:
            return f"{problem} translation {xy.tolist()}"
        if not np.isfinite(q).all() or abs(np.linalg.norm(q) - 1.0) > 1e-2:
            return f"bad_rotation quaternion {q.tolist()} is not a unit quaternion"
        if not np.isfinite(size).all() or (size < 0).any():
            return f"bad_size {size.tolist()}"
        return None
