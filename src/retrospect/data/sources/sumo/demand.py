"""Traffic demand: a distribution of heterogeneous drivers and random trips through the network.

Each network gets its own ``vTypeDistribution`` of driver types whose traits (desired speed factor, acceleration,
deceleration, time headway, imperfection, lane-change eagerness) are never shown to the model. They persist for a
vehicle's whole trip: the systematic error retrospection was meant to pick up from past mistakes. Whether it does is
measured by ``tables/drivers.py`` (on a trained predictor it hardly does: README, "What the gain follows").
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from retrospect.data.sources.sumo.simulate import SumoTools, run_tool

#: Name of the vTypeDistribution every trip refers to.
DISTRIBUTION_ID = "drivers"

CAR_FOLLOW_MODELS = ("IDM", "Krauss", "EIDM", "ACC", "CACC", "W99", "Wiedemann", "KraussPS")


@dataclass(frozen=True)
class DriverSettings:
    """Ranges driver types are drawn from, uniformly and independently per type.

    SUMO's IDM ignores ``sigma`` (checked with SUMO 1.28: identical trajectories for sigma 0 and 0.8), so
    driver
    imperfection only acts on types whose car-following model uses it (Krauss); ``car_follow_models`` is a
    list
    drawn from uniformly per type, so repeating an entry weights it.
    """

    num_driver_types: int
    car_follow_models: tuple[str, ...]
    speed_factor: tuple[float, float]  # x lane speed limit
    accel: tuple[float, float]  # m/s^2
    decel: tuple[float, float]  # m/s^2, comfortable braking
    tau: tuple[float, float]  # s, desired time headway
    sigma: tuple[float, float]  # driver imperfection (Krauss dawdling)
    min_gap: tuple[float, float]  # m, standstill gap
    lc_speed_gain: tuple[float, float]  # eagerness to change lanes for speed
    lc_assertive: tuple[float, float]  # willingness to accept small gaps
    vehicle_length: tuple[float, float]  # m (visible to the model through RolloutSample.sizes)
    vehicle_width: tuple[float, float]  # m

    def check(self) -> None:
        if self.num_driver_types < 1:
            raise ValueError(f"num_driver_types must be >= 1, got {self.num_driver_types}")
        unknown = set(self.car_follow_models) - set(CAR_FOLLOW_MODELS)
        if not self.car_follow_models or unknown:
            raise ValueError(
                f"car_follow_models must be a non-empty list of {CAR_FOLLOW_MODELS}, "
                f"got {list(self.car_follow_models)}"
            )
        for name in (
            "speed_factor",
            "accel",
            "decel",
            "tau",
            "sigma",
            "min_gap",
            "lc_speed_gain",
            "lc_assertive",
            "vehicle_length",
            "vehicle_width",
        ):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"{name} must be a range [lo, hi] with 0 <= lo <= hi, got [{lo}, {hi}]")
        if not self.sigma[1] <= 1.0:
            raise ValueError(f"sigma must lie in [0, 1], got {list(self.sigma)}")


@dataclass(frozen=True)
class DriverType:
    """One vType; ``length``/``width`` are the only traits the model may see."""

    id: str
    car_follow_model: str
    speed_factor: float
    accel: float
    decel: float
    tau: float
    sigma: float
    min_gap: float
    lc_speed_gain: float
    lc_assertive: float
    length: float
    width: float


def sample_driver_types(rng: np.random.Generator, settings: DriverSettings) -> list[DriverType]:
    """Draw ``settings.num_driver_types`` driver types."""
    types = []
    traits = ("speed_factor", "accel", "decel", "tau", "sigma", "min_gap", "lc_speed_gain", "lc_assertive")
    for i in range(settings.num_driver_types):
        u = {name: float(rng.uniform(*getattr(settings, name))) for name in traits}
        length, width = (
            float(rng.uniform(*settings.vehicle_length)),
            float(rng.uniform(*settings.vehicle_width)),
        )
        model = str(rng.choice(list(settings.car_follow_models)))
        types.append(DriverType(f"driver{i:03d}", model, **u, length=length, width=width))
    return types


def write_vtype_distribution(types: list[DriverType], path: Path) -> Path:
    """Write an additional file with one ``vTypeDistribution`` (id ``DISTRIBUTION_ID``) of equally likely
    types."""
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<additional>",
        f'  <vTypeDistribution id="{DISTRIBUTION_ID}">',
    ]
    for t in types:
        # speedDev=0: the type's speed factor is the driver's, not the mean of a further per-vehicle draw.
        # emergencyDecel above decel so hard-braking drivers are not flagged as emergency braking by SUMO.
        attrs = {
            "id": t.id,
            "vClass": "passenger",
            "carFollowModel": t.car_follow_model,
            "speedFactor": f"{t.speed_factor:.4f}",
            "speedDev": "0",
            "accel": f"{t.accel:.4f}",
            "decel": f"{t.decel:.4f}",
            "emergencyDecel": f"{max(9.0, t.decel + 1.0):.4f}",
            "tau": f"{t.tau:.4f}",
            "sigma": f"{t.sigma:.4f}",
            "minGap": f"{t.min_gap:.4f}",
            "lcSpeedGain": f"{t.lc_speed_gain:.4f}",
            "lcAssertive": f"{t.lc_assertive:.4f}",
            "length": f"{t.length:.3f}",
            "width": f"{t.width:.3f}",
            "probability": "1",
        }
        lines.append("    <vType " + " ".join(f"{k}={quoteattr(v)}" for k, v in attrs.items()) + "/>")
    lines += ["  </vTypeDistribution>", "</additional>", ""]
    path.write_text("\n".join(lines))
    return path


@dataclass(frozen=True)
class DemandSettings:
    """How many trips and where (``insertion_density`` is a (lo, hi) range drawn per network)."""

    insertion_density: tuple[float, float]  # vehicles per hour per km of road
    fringe_factor: float  # weight of fringe edges as trip ends: most traffic enters from outside
    min_trip_distance: float  # m, straight-line distance between a trip's start and end edges

    def check(self) -> None:
        lo, hi = self.insertion_density
        if not 0 < lo <= hi:
            raise ValueError(
                f"insertion_density must be a range [lo, hi] with 0 < lo <= hi, got [{lo}, {hi}]"
            )
        if self.fringe_factor < 1:
            raise ValueError(f"fringe_factor must be >= 1, got {self.fringe_factor}")
        if self.min_trip_distance < 0:
            raise ValueError(f"min_trip_distance must be >= 0, got {self.min_trip_distance}")


def generate_trips(
    net: Path,
    vtypes: Path,
    out: Path,
    end: float,
    density: float,
    settings: DemandSettings,
    seed: int,
    tools: SumoTools,
) -> Path:
    """Run randomTrips.py: departures over [0, end) at ``density`` veh/h/km, routed (``--validate``) into
    ``out``."""
    cmd = [
        str(tools.python),
        str(tools.random_trips),
        f"--net-file={net}",
        f"--additional-files={vtypes}",
        f"--output-trip-file={out}",
        "--begin=0",
        f"--end={end:.1f}",
        f"--insertion-density={density:.3f}",
        f"--fringe-factor={settings.fringe_factor}",
        f"--min-distance={settings.min_trip_distance:.1f}",
        f"--seed={seed}",
        f'--trip-attributes=type="{DISTRIBUTION_ID}" departLane="best" departSpeed="max"',
        "--validate",
    ]
    run_tool(cmd, out.parent, tools)
    return out
