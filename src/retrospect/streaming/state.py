"""What a live predictor remembers, all of it bounded: the last frames of every agent and each target's last
predictions (and, for a predictor with latent memory, its last memory entries).

``AgentTracks`` holds the agents seen in the last ``window`` frames in fixed arrays indexed by slot, with a ring over
time (column ``t % window`` holds frame t); an agent unseen for ``window`` frames gives its slot back. A long drive
therefore costs as much memory as its busiest ``window`` frames, however many agents come and go.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import torch

from retrospect.data.scenario import AgentType
from retrospect.errors import StreamingInputError


@dataclass(frozen=True)
class Frame:
    """The agent states measured at frame ``index`` (frames are the data's time grid, ``dt`` apart).

    ids n strings; positions (n, 2) and velocities (n, 2) world metres and m/s; headings (n,) rad;
    types (n,) ``AgentType`` codes; sizes (n, 2) length, width in m. An agent absent from a frame was not measured.
    """

    index: int
    ids: Sequence[str]
    positions: np.ndarray
    headings: np.ndarray
    velocities: np.ndarray
    types: np.ndarray
    sizes: np.ndarray

    def validate(self) -> None:
        n = len(self.ids)
        where = f"frame {self.index}"
        expected = {"positions": (n, 2), "headings": (n,), "velocities": (n, 2), "types": (n,), "sizes": (n, 2)}
        for name, shape in expected.items():
            got = np.shape(getattr(self, name))
            if got != shape:
                raise StreamingInputError(f"{where}: {name} has shape {got}, expected {shape} for its {n} ids")
        if len(set(self.ids)) != n:
            dup = next(i for i in self.ids if list(self.ids).count(i) > 1)
            raise StreamingInputError(f"{where}: agent id {dup!r} appears twice; give each agent one state per frame")
        for name in ("positions", "headings", "velocities", "sizes"):
            values = np.asarray(getattr(self, name), np.float64)
            bad = ~np.isfinite(values).all(axis=tuple(range(1, values.ndim)))
            if bad.any():
                raise StreamingInputError(f"{where}: {name} of agent {self.ids[int(np.argmax(bad))]!r} is not finite")
        known = {int(v) for v in AgentType}
        unknown = sorted(set(np.asarray(self.types).astype(int).tolist()) - known)
        if unknown:
            raise StreamingInputError(f"{where}: unknown agent type codes {unknown} (AgentType has {sorted(known)})")


class AgentTracks:
    """The last ``window`` frames of all agents: xy (C, W, 2), yaw (C, W), vel (C, W, 2) float64, valid (C, W),
    per slot types (C,), sizes (C, 2), first_seen / last_seen frame (C,); C grows (doubling) only when more agents
    are present at once than ever before."""

    def __init__(self, window: int, capacity: int = 16):
        self.window = window
        self.slot_of: dict[str, int] = {}
        self.ids: list[str | None] = []
        self.now: int | None = None  # the latest frame index
        self._allocate(capacity)

    def _allocate(self, capacity: int) -> None:
        old = len(self.ids)
        w = self.window

        def grow(name: str, shape: tuple, dtype, fill=0) -> None:
            new = np.full((capacity, *shape), fill, dtype)
            if old:
                new[:old] = getattr(self, name)
            setattr(self, name, new)

        grow("xy", (w, 2), np.float64)
        grow("yaw", (w,), np.float64)
        grow("vel", (w, 2), np.float64)
        grow("valid", (w,), bool, False)
        grow("types", (), np.int64)
        grow("sizes", (2,), np.float32)
        grow("first_seen", (), np.int64, -1)
        grow("last_seen", (), np.int64, -1)
        self.ids.extend([None] * (capacity - old))
        self.free = [s for s in range(capacity - 1, old - 1, -1)] + getattr(self, "free", [])

    @property
    def capacity(self) -> int:
        return len(self.ids)

    def __len__(self) -> int:
        return len(self.slot_of)

    def column(self, index: int) -> int:
        return index % self.window

    def columns(self, first: int, last: int) -> np.ndarray:
        """Ring columns of frames first..last (inclusive, oldest first); they must lie in the window."""
        if self.now is None or first < self.now - self.window + 1 or last > self.now:
            raise IndexError(f"frames {first}..{last} are outside the stored window ending at frame {self.now}")
        return np.arange(first, last + 1) % self.window

    def add(self, frame: Frame) -> np.ndarray:
        """Store ``frame`` (frame indices must increase; skipped frames count as measuring nothing); -> its slots."""
        if self.now is not None and frame.index <= self.now:
            raise StreamingInputError(
                f"frame {frame.index} after frame {self.now}: frames must come in increasing order (reset() starts "
                "a new scene)"
            )
        first_new = frame.index if self.now is None else self.now + 1
        for t in range(max(first_new, frame.index - self.window + 1), frame.index + 1):
            self.valid[:, self.column(t)] = False  # frames never measured, or about to be overwritten
        self.now = frame.index
        self.forget(frame.index)
        slots = np.empty(len(frame.ids), np.int64)
        for i, agent in enumerate(frame.ids):
            slot = self.slot_of.get(agent)
            if slot is None:
                if not self.free:
                    self._allocate(2 * self.capacity)
                slot = self.free.pop()
                self.slot_of[agent] = slot
                self.ids[slot] = agent
                self.first_seen[slot] = frame.index
            slots[i] = slot
        c = self.column(frame.index)
        self.xy[slots, c] = frame.positions
        self.yaw[slots, c] = frame.headings
        self.vel[slots, c] = frame.velocities
        self.valid[slots, c] = True
        self.types[slots] = np.asarray(frame.types, np.int64)
        self.sizes[slots] = frame.sizes
        self.last_seen[slots] = frame.index
        return slots

    def forget(self, now: int) -> list[str]:
        """Give back the slots of agents unseen for ``window`` frames (nothing of them is left in the ring)."""
        gone = [a for a, s in self.slot_of.items() if self.last_seen[s] <= now - self.window]
        for agent in gone:
            slot = self.slot_of.pop(agent)
            self.ids[slot] = None
            self.first_seen[slot] = self.last_seen[slot] = -1
            self.free.append(slot)
        return gone


@dataclass
class PastPrediction:
    """One stored step of a target: made at frame ``index`` from ``pose`` (x, y, yaw; world); ``trajectory`` (F, 2)
    the most likely mode of the corrected output in that pose's frame (what the offline buffer stores)."""

    index: int
    pose: np.ndarray
    trajectory: torch.Tensor


@dataclass
class MemoryEntry:
    """The state one step of a target left for its predictor's latent memory (``models/memory.py``): made at frame
    ``index`` from ``pose`` (x, y, yaw; world); ``entry`` (E,) in that pose's frame."""

    index: int
    pose: np.ndarray
    entry: torch.Tensor


@dataclass
class TargetState:
    """A tracked target: its agent's id, its last ``maxlen`` predictions (older ones can never be shown) and its
    last memory entries (as many as the predictor's memory reads)."""

    agent_id: str
    first_seen: int
    predictions: deque = field(default_factory=deque)
    memory: deque = field(default_factory=lambda: deque(maxlen=0))

    @staticmethod
    def new(agent_id: str, first_seen: int, buffer_size: int, memory_size: int = 0) -> "TargetState":
        return TargetState(agent_id, first_seen, deque(maxlen=max(buffer_size, 1)), deque(maxlen=memory_size))
