"""The typed data model every source produces: recordings, scenarios and lane maps (world metres)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from retrospect.errors import ScenarioValidationError


class AgentType(IntEnum):
    VEHICLE = 0
    PEDESTRIAN = 1
    CYCLIST = 2
    OTHER = 3


#: Columns of ``LaneMap.attributes``.
LANE_ATTRIBUTES = ("is_intersection", "speed_limit", "turn_direction")


@dataclass(frozen=True)
class LaneMap:
    """Lane centerlines as polylines in world metres.

    centerlines: list of (n_i, 2) float arrays, n_i >= 2.
    attributes: (n_lanes, 3) float32, columns ``LANE_ATTRIBUTES``: is_intersection in {0, 1}, speed limit in m/s
        (0 when unknown), turn direction in {-1 right, 0 straight, 1 left}.
    ids: one string per lane (the source's lane id).
    """

    centerlines: list[np.ndarray]
    attributes: np.ndarray
    ids: list[str]

    @staticmethod
    def empty() -> "LaneMap":
        return LaneMap([], np.zeros((0, len(LANE_ATTRIBUTES)), np.float32), [])

    def __len__(self) -> int:
        return len(self.centerlines)

    def validate(self, where: str = "") -> None:
        n = len(self.centerlines)
        if self.attributes.shape != (n, len(LANE_ATTRIBUTES)):
            raise ScenarioValidationError(
                f"{where}: lane attributes have shape {self.attributes.shape}, expected ({n}, {len(LANE_ATTRIBUTES)})"
            )
        if len(self.ids) != n:
            raise ScenarioValidationError(f"{where}: {len(self.ids)} lane ids for {n} centerlines")
        for i, line in enumerate(self.centerlines):
            if line.ndim != 2 or line.shape[1] != 2 or line.shape[0] < 2:
                raise ScenarioValidationError(
                    f"{where}: lane {self.ids[i]!r} has shape {line.shape}, expected (n>=2, 2)"
                )
            if not np.isfinite(line).all():
                raise ScenarioValidationError(f"{where}: lane {self.ids[i]!r} has non-finite points")


@dataclass(frozen=True)
class Recording:
    """Tracks of all agents over a common time grid, with the map around them.

    Shapes (A agents, T timesteps, spaced ``dt`` seconds):
        positions (A, T, 2) float, world metres; headings (A, T) rad; velocities (A, T, 2) m/s;
        valid (A, T) bool; sizes (A, 2) length, width in m; types (A,) int ``AgentType``; agent_ids A strings.
    Values where ``valid`` is False are ignored (by convention zero).
    """

    source_id: str
    dt: float
    positions: np.ndarray
    headings: np.ndarray
    velocities: np.ndarray
    valid: np.ndarray
    sizes: np.ndarray
    types: np.ndarray
    agent_ids: list[str]
    lanes: LaneMap = field(default_factory=LaneMap.empty)

    @property
    def num_agents(self) -> int:
        return self.positions.shape[0]

    @property
    def num_steps(self) -> int:
        return self.positions.shape[1]

    def validate(self) -> None:
        where = f"recording {self.source_id!r}"
        a, t = self.valid.shape if self.valid.ndim == 2 else (-1, -1)
        expected = {
            "positions": (a, t, 2),
            "headings": (a, t),
            "velocities": (a, t, 2),
            "valid": (a, t),
            "sizes": (a, 2),
            "types": (a,),
        }
        for name, shape in expected.items():
            got = getattr(self, name).shape
            if got != shape:
                raise ScenarioValidationError(f"{where}: {name} has shape {got}, expected {shape}")
        if self.valid.dtype != bool:
            raise ScenarioValidationError(f"{where}: valid must be bool, got {self.valid.dtype}")
        if len(self.agent_ids) != a:
            raise ScenarioValidationError(f"{where}: {len(self.agent_ids)} agent ids for {a} agents")
        if not self.dt > 0:
            raise ScenarioValidationError(f"{where}: dt must be positive, got {self.dt}")
        for name in ("positions", "headings", "velocities"):
            values = getattr(self, name)[self.valid]
            if not np.isfinite(values).all():
                bad = np.argwhere(~np.isfinite(getattr(self, name)).reshape(a, t, -1).all(-1) & self.valid)[0]
                raise ScenarioValidationError(
                    f"{where}: {name} is not finite for agent {self.agent_ids[bad[0]]!r} at step {bad[1]}"
                )
        known = {int(v) for v in AgentType}
        unknown = set(np.unique(self.types).tolist()) - known
        if unknown:
            raise ScenarioValidationError(f"{where}: unknown agent type codes {sorted(unknown)}")
        self.lanes.validate(where)


@dataclass(frozen=True)
class Scenario(Recording):
    """A recording cut around one target agent (index ``target``), long enough for one rollout."""

    target: int = 0

    def validate(self) -> None:
        super().validate()
        if not 0 <= self.target < self.num_agents:
            raise ScenarioValidationError(
                f"scenario {self.source_id!r}: target index {self.target} outside 0..{self.num_agents - 1}"
            )
