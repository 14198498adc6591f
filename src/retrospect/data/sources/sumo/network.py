"""Random road networks from ``netgenerate``: grid, spider and random layouts with varied lanes, lengths,
junctions.

Every network is drawn from a numpy ``Generator`` seeded per (data seed, split, index), so a split's networks
are
reproducible and train/val never share one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retrospect.data.sources.sumo.simulate import SumoTools, run_tool

LAYOUTS = ("grid", "spider", "random")
JUNCTION_TYPES = ("traffic_light", "priority", "right_before_left", "allway_stop", "priority_stop")


@dataclass(frozen=True)
class NetworkSettings:
    """Ranges the networks of a split are drawn from. ``(lo, hi)`` pairs are sampled uniformly (ints
    inclusive)."""

    layouts: tuple[str, ...]
    junction_types: tuple[str, ...]
    lane_numbers: tuple[int, int]
    edge_length: tuple[float, float]
    speed_limit: tuple[float, float]
    network_size: tuple[int, int]  # ~junctions per side; see NetworkSpec.size
    random_lane_fraction: float

    def check(self) -> None:
        """Raise ValueError naming the field when a setting cannot produce a network."""
        bad_layouts = set(self.layouts) - set(LAYOUTS)
        if not self.layouts or bad_layouts:
            raise ValueError(f"layouts must be a non-empty subset of {LAYOUTS}, got {list(self.layouts)}")
        bad_junctions = set(self.junction_types) - set(JUNCTION_TYPES)
        if not self.junction_types or bad_junctions:
            raise ValueError(
                f"junction_types must be a non-empty subset of {JUNCTION_TYPES}, "
                f"got {list(self.junction_types)}"
            )
        for name, lo_min in (
            ("lane_numbers", 1),
            ("edge_length", 20.0),
            ("speed_limit", 1.0),
            ("network_size", 2),
        ):
            lo, hi = getattr(self, name)
            if not lo_min <= lo <= hi:
                raise ValueError(
                    f"{name} must be a range [lo, hi] with {lo_min} <= lo <= hi, got [{lo}, {hi}]"
                )
        if not 0.0 <= self.random_lane_fraction <= 1.0:
            raise ValueError(f"random_lane_fraction must be in [0, 1], got {self.random_lane_fraction}")


@dataclass(frozen=True)
class NetworkSpec:
    """One concrete network: what ``netgenerate`` is asked to build."""

    layout: str
    junction_type: str
    lanes: int  # default lane count (the maximum when ``random_lanes``)
    random_lanes: bool  # draw each edge's lane count from [1, lanes]
    edge_length: float  # metres between junctions (spider: ring spacing; random: mean edge length)
    speed_limit: float  # m/s
    size: int  # grid: junctions per side; spider: size - 1 rings (2..3); random: size * (size + 1) junctions
    arms: int  # spider arms (unused otherwise)
    seed: int

    def netgenerate_args(self) -> list[str]:
        """Command line options for ``netgenerate`` (without the binary and output file)."""
        L = f"{self.edge_length:.1f}"
        if self.layout == "grid":
            args = ["--grid", f"--grid.number={self.size}", f"--grid.length={L}", f"--grid.attach-length={L}"]
        elif self.layout == "spider":
            args = [
                "--spider",
                f"--spider.arm-number={self.arms}",
                f"--spider.circle-number={max(2, min(self.size - 1, 3))}",
                f"--spider.space-radius={L}",
                f"--spider.attach-length={L}",
            ]
        elif self.layout == "random":
            # Random nodes on a jittered grid keep edges near the requested length and the net connected.
            args = [
                "--rand",
                "--rand.grid",
                f"--rand.iterations={self.size * (self.size + 1)}",
                f"--rand.min-distance={self.edge_length * 0.8:.1f}",
                f"--rand.max-distance={self.edge_length * 1.6:.1f}",
                "--rand.connectivity=0.9",
                f"--perturb-x={self.edge_length * 0.15:.1f}",
                f"--perturb-y={self.edge_length * 0.15:.1f}",
            ]
        else:  # guarded by NetworkSettings.check
            raise ValueError(f"unknown layout {self.layout!r}")
        if self.junction_type == "traffic_light":
            # Guessing places signals at the real intersections; dead ends and attach points stay priority
            # nodes.
            args += ["--default.junctions.type=priority", "--tls.guess", "--tls.guess.threshold=0"]
        else:
            args += [f"--default.junctions.type={self.junction_type}"]
        args += [
            f"--default.lanenumber={self.lanes}",
            f"--default.speed={self.speed_limit:.2f}",
            "--no-turnarounds",
            f"--seed={self.seed}",
        ]
        if self.random_lanes:
            args.append("--random-lanenumber")
        return args


def sample_network(rng: np.random.Generator, settings: NetworkSettings, seed: int) -> NetworkSpec:
    """Draw one network from ``settings``; ``seed`` is handed to netgenerate's own randomness."""
    layout = str(rng.choice(list(settings.layouts)))
    return NetworkSpec(
        layout=layout,
        junction_type=str(rng.choice(list(settings.junction_types))),
        lanes=int(rng.integers(settings.lane_numbers[0], settings.lane_numbers[1] + 1)),
        random_lanes=bool(rng.random() < settings.random_lane_fraction),
        edge_length=float(rng.uniform(*settings.edge_length)),
        speed_limit=float(rng.uniform(*settings.speed_limit)),
        size=int(rng.integers(settings.network_size[0], settings.network_size[1] + 1)),
        arms=int(rng.integers(4, 8)),
        seed=seed,
    )


def build_network(spec: NetworkSpec, out: Path, tools: SumoTools) -> Path:
    """Run netgenerate for ``spec``, writing ``out`` (a .net.xml); returns ``out``."""
    run_tool([str(tools.netgenerate), *spec.netgenerate_args(), f"--output-file={out}"], out.parent, tools)
    return out
