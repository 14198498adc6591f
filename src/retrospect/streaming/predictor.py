"""``StreamingPredictor``: a trained closed-loop system run live, one frame at a time.

Feed a scene with ``set_map(lanes)`` once and ``step(frame)`` for every frame. A target is predicted at the frame its
track has T_h + 1 frames (its first step, as the first step of an offline rollout) and every ``stride`` frames after
that, whenever it is measured then; all targets due at a frame go through the predictor in one batch, then through
the head with their error buffers, and the most likely corrected mode is stored for the buffer of later steps (as in
``ClosedLoopSystem.rollout``). A predictor with latent memory gets each target's entries of its last M steps and
leaves this step's. State is bounded: agents and targets unseen for the stored window are forgotten.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from retrospect.data.lanes import segment_lanes
from retrospect.data.rollout import RolloutSpec
from retrospect.data.scenario import AgentType, LaneMap
from retrospect.errors import StreamingConfigError
from retrospect.heads.buffer import BufferView, ErrorBuffer
from retrospect.streaming.buffer_view import live_buffer_view
from retrospect.streaming.memory_view import live_memory_view
from retrospect.streaming.runtime import TracedModule
from retrospect.streaming.state import AgentTracks, Frame, MemoryEntry, PastPrediction, TargetState
from retrospect.streaming.views import step_views
from retrospect.systems.closed_loop import ClosedLoopSystem

TARGET_SELECTIONS = ("moving_vehicles", "ids")
RUNTIMES = ("eager", "torchscript")  # torchscript: predictor and head as frozen traces (streaming/runtime.py)


@dataclass(frozen=True)
class TargetPolicy:
    """Which agents are targets. ``moving_vehicles``: a vehicle becomes one the first time it is measured faster
    than ``min_speed`` m/s, and stays one while it is tracked; ``ids``: exactly the agents in ``ids``."""

    select: str = "moving_vehicles"
    ids: tuple[str, ...] = ()
    min_speed: float = 1.0

    def __post_init__(self) -> None:
        if self.select not in TARGET_SELECTIONS:
            raise StreamingConfigError(f"targets={self.select!r} is not one of {TARGET_SELECTIONS}")
        if self.select == "ids" and not self.ids:
            raise StreamingConfigError("targets=ids needs target_ids=[<agent id>, ...]")

    def chooses(self, frame: Frame) -> np.ndarray:
        """(n,) bool: which of the frame's agents this policy makes targets."""
        if self.select == "ids":
            wanted = set(self.ids)
            return np.array([i in wanted for i in frame.ids], bool)
        speed = np.linalg.norm(np.asarray(frame.velocities, np.float64).reshape(-1, 2), axis=-1)
        return (np.asarray(frame.types) == int(AgentType.VEHICLE)) & (speed >= self.min_speed)


@dataclass
class LivePrediction:
    """One target's prediction at frame ``index``, world coordinates.

    pose (3,) the target's x, y, yaw; modes (K, F, 2); probs (K,); context_ids: the agents in its input (itself
    first). What its error buffer held, as the head saw it: past_present (B,) whether the prediction of j steps ago
    exists (slot j-1), past_predictions / past_truth (B, F, 2) its measured points and their measurements (NaN at
    the points not measured yet), past_measured (B, F) which points those are.
    """

    agent_id: str
    index: int
    pose: np.ndarray
    modes: np.ndarray
    probs: np.ndarray
    context_ids: list[str]
    past_present: np.ndarray
    past_predictions: np.ndarray
    past_truth: np.ndarray
    past_measured: np.ndarray


def spec_from_data_config(data: dict) -> RolloutSpec:
    """The preprocessing of a data config (history, future, stride, radii, lane sampling) as a ``RolloutSpec``."""
    missing = [k for k in ("history", "future", "steps") if k not in data]
    if missing:
        raise StreamingConfigError(f"the data config lacks {missing}; pass a checkpoint of retrospect.train")
    return RolloutSpec.of(data)


def to_world(points: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Points (N, ..., 2) in the frames of poses (N, 3) -> world."""
    extra = (None,) * (points.ndim - 2)
    c, s = np.cos(poses[:, 2])[(slice(None), *extra)], np.sin(poses[:, 2])[(slice(None), *extra)]
    x, y = points[..., 0], points[..., 1]
    return np.stack([c * x - s * y, s * x + c * y], -1) + poses[(slice(None), *extra, slice(0, 2))]


class StreamingPredictor:
    """A ``ClosedLoopSystem`` fed frame by frame. ``spec`` is the training data's preprocessing (see
    ``spec_from_data_config``); ``policy`` picks the targets; ``runtime`` runs the networks eagerly or as frozen
    TorchScript traces (faster per step, equal to float rounding; ``streaming/runtime.py``)."""

    def __init__(self, system: ClosedLoopSystem, spec: RolloutSpec, policy: TargetPolicy | None = None,
                 runtime: str = "eager"):  # fmt: skip
        if runtime not in RUNTIMES:
            raise StreamingConfigError(f"runtime={runtime!r} is not one of {RUNTIMES}")
        if system.head is not None and system.store_prediction != "most_likely":
            raise StreamingConfigError(f"the checkpoint's buffer stores the {system.store_prediction!r} mode, an "
                                       "oracle choice that needs the ground truth; live prediction needs "
                                       "'most_likely' (system.buffer.store)")  # fmt: skip
        history = (system.hparams.model or {}).get("history_len", spec.history)
        if (history, system.future_len) != (spec.history, spec.future):
            raise StreamingConfigError(f"the preprocessing (history {spec.history}, future {spec.future}) does not fit "
                                       f"the model (history {history}, future {system.future_len})")  # fmt: skip
        self.system = system.eval()
        self.spec, self.policy = spec, policy or TargetPolicy()
        traced = runtime == "torchscript"
        self.run_predictor = TracedModule(system.predictor) if traced else system.predictor
        self.run_head = TracedModule(system.head) if traced and system.head is not None else system.head
        self.buffer_size = system.buffer_size if system.head is not None else 0
        self.memory_size = getattr(system.predictor, "memory_size", 0)  # steps of latent memory (LAformer memory=M)
        # what a step reads: the history window, the frames measured since the oldest buffer entry, and a target kept
        # as long as its oldest memory entry can be read
        self.window = max(spec.history + 1, self.buffer_size * spec.stride, self.memory_size * spec.stride)
        self.reset()

    @classmethod
    def from_checkpoint(cls, path: str | Path, policy: TargetPolicy | None = None, data_config: dict | None = None,
                        runtime: str = "eager") -> "StreamingPredictor":  # fmt: skip
        """From a checkpoint of ``retrospect.train``; the preprocessing is its stored data config unless given."""
        system = ClosedLoopSystem.load_from_checkpoint(str(path), map_location="cpu")
        data = data_config if data_config is not None else system.hparams.get("data_config")
        if not data:
            raise StreamingConfigError(f"checkpoint {path} holds no data config; pass data_config=")
        return cls(system, spec_from_data_config(dict(data)), policy, runtime)

    # ---- scene -------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """A new scene: forget every agent and target (the map stays until ``set_map``)."""
        self.tracks = AgentTracks(self.window)
        self.targets: dict[str, TargetState] = {}
        if not hasattr(self, "lanes"):
            self.set_map(LaneMap.empty())

    def set_map(self, lanes: LaneMap) -> None:
        """The lane map of the scene (world coordinates); cut into segments once, as the offline samples are."""
        if lanes is getattr(self, "lanes", None):
            return
        lanes.validate("StreamingPredictor.set_map")
        self.lanes, self.segments = lanes, segment_lanes(lanes, self.spec.lane_points, self.spec.lane_spacing)

    def state_size(self) -> dict[str, int]:
        """What is held now: agents, slot capacity, targets, stored predictions (all bounded over a drive)."""
        return {"agents": len(self.tracks), "capacity": self.tracks.capacity, "targets": len(self.targets),
                "predictions": sum(len(t.predictions) for t in self.targets.values()),
                "memory": sum(len(t.memory) for t in self.targets.values())}  # fmt: skip

    # ---- one frame ---------------------------------------------------------------------------------------------
    def step(self, frame: Frame) -> list[LivePrediction]:
        """Take the measurements of one frame; -> the predictions of the targets due at it (possibly none)."""
        frame.validate()
        now = frame.index
        for agent in self.tracks.forget(now):
            self.targets.pop(agent, None)
        slots = self.tracks.add(frame)
        for agent, slot, chosen in zip(frame.ids, slots, self.policy.chooses(frame)):
            if chosen and agent not in self.targets:
                self.targets[agent] = TargetState.new(agent, int(self.tracks.first_seen[slot]), self.buffer_size,
                                                      self.memory_size)  # fmt: skip
        due = [t for t in self.targets.values() if self._due(t, now)]
        return self._predict(due, now) if due else []

    def _due(self, target: TargetState, now: int) -> bool:
        slot = self.tracks.slot_of[target.agent_id]
        since = now - target.first_seen - self.spec.history
        return self.tracks.last_seen[slot] == now and since >= 0 and since % self.spec.stride == 0

    @torch.inference_mode()
    def _predict(self, due: list[TargetState], now: int) -> list[LivePrediction]:
        slots = np.array([self.tracks.slot_of[t.agent_id] for t in due])
        views = step_views(self.tracks, slots, now, self.spec, self.segments)
        if self.memory_size:
            views.inputs.memory = live_memory_view(due, views.poses, now, self.memory_size, self.spec.stride,
                                                   self.system.predictor.memory.entry_dim)  # fmt: skip
        pred = self.run_predictor(views.inputs)
        if self.memory_size:
            for i, target in enumerate(due):
                target.memory.append(MemoryEntry(now, views.poses[i], pred.aux["memory_entry"][i].clone()))
        loc, probs = pred.loc, pred.probs
        n, k, f = loc.shape[:3]
        b = max(self.buffer_size, 1)
        if self.system.head is None:
            out, view = loc, ErrorBuffer.empty_view(n, b, f)
        else:
            if self.system.blank_buffer:  # the diagnostic of eval.blank_buffer: the head never sees its buffer
                view = ErrorBuffer.empty_view(n, b, f)
            else:
                view = live_buffer_view(due, slots, views.poses, now, self.tracks, b, self.spec.stride, f)
            out = loc + self.run_head(loc, view)
            stored = out[torch.arange(n), probs.argmax(-1)]
            for i, target in enumerate(due):
                target.predictions.append(PastPrediction(now, views.poses[i], stored[i].clone()))
        return self._report(due, now, views.poses, views.context, out, probs, view)

    def _report(self, due, now, poses, context, out, probs, view: BufferView) -> list[LivePrediction]:
        feats = view.features.numpy()
        modes = to_world(out.numpy().astype(np.float64), poses)
        past_pred = to_world(feats[..., 0:2].astype(np.float64), poses)
        past_truth = to_world(feats[..., 2:4].astype(np.float64), poses)
        measured = feats[..., 7] > 0
        past_pred[~measured] = past_truth[~measured] = np.nan
        ids = self.tracks.ids
        return [
            LivePrediction(agent_id=t.agent_id, index=now, pose=poses[i], modes=modes[i], probs=probs[i].numpy(),
                           context_ids=[ids[s] for s in context[i] if s >= 0], past_present=view.present[i].numpy(),
                           past_predictions=past_pred[i], past_truth=past_truth[i], past_measured=measured[i])
            for i, t in enumerate(due)
        ]  # fmt: skip

