"""The embedded default data source: SUMO traffic generated locally, one random network per simulation.

Network ``i`` of split ``s`` is drawn from ``stable_seed(seed, s, i)``, so train and val never share a network and
the same data seed always gives identical arrays. Networks are simulated in parallel processes (each in its own
temporary directory) and their rollouts are yielded in network order.
"""

from __future__ import annotations

import hashlib
import logging
import multiprocessing
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterator, List, Optional, Sequence

import numpy as np
from omegaconf import MISSING
from tqdm import tqdm

from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec, cut_rollouts
from retrospect.data.scenario import Recording
from retrospect.data.sources.sumo.demand import (
    DemandSettings,
    DriverSettings,
    generate_trips,
    sample_driver_types,
    write_vtype_distribution,
)
from retrospect.data.sources.sumo.network import NetworkSettings, build_network, sample_network
from retrospect.data.sources.sumo.simulate import (
    SimulationSettings,
    SumoTools,
    find_tools,
    read_fcd,
    read_lanes,
    run_sumo,
)
from retrospect.errors import DataSourceError, NoScenariosError

log = logging.getLogger(__name__)


class SumoConfigError(DataSourceError, ValueError):
    """A SUMO source setting is out of range or inconsistent."""


@dataclass
class SumoSourceConfig:
    """Schema of ``data.source`` for SUMO. (lo, hi) lists are ranges drawn from uniformly (per network or type)."""

    _target_: str = "retrospect.data.sources.sumo.source.SumoSource"
    dt: float = MISSING  # s between recorded steps (= fcd period); conf files set ${..dt}
    train_networks: int = 12
    val_networks: int = 4
    duration: float = 240.0  # s recorded per network, after the warm-up
    warmup: float = 60.0  # s simulated before recording starts, so the network is filled with traffic
    # Road networks (netgenerate).
    layouts: List[str] = field(default_factory=lambda: ["grid", "spider", "random"])
    junction_types: List[str] = field(default_factory=lambda: ["traffic_light", "priority", "right_before_left"])
    lane_numbers: List[int] = field(default_factory=lambda: [1, 3])
    edge_length: List[float] = field(default_factory=lambda: [100.0, 220.0])  # m
    speed_limit: List[float] = field(default_factory=lambda: [11.1, 16.7])  # m/s (40-60 km/h)
    network_size: List[int] = field(default_factory=lambda: [3, 5])
    random_lane_fraction: float = 0.5  # share of networks whose edges get 1..lanes lanes at random
    # Demand (randomTrips.py).
    insertion_density: List[float] = field(default_factory=lambda: [150.0, 300.0])  # veh / h / km of road
    fringe_factor: float = 5.0
    min_trip_distance: float = 250.0  # m
    # Hidden driver traits (vTypeDistribution per network).
    num_driver_types: int = 60
    car_follow_models: List[str] = field(default_factory=lambda: ["IDM", "IDM", "Krauss"])
    speed_factor: List[float] = field(default_factory=lambda: [0.7, 1.3])
    accel: List[float] = field(default_factory=lambda: [1.0, 4.0])  # m/s^2
    decel: List[float] = field(default_factory=lambda: [2.5, 6.0])  # m/s^2
    tau: List[float] = field(default_factory=lambda: [0.6, 2.5])  # s
    sigma: List[float] = field(default_factory=lambda: [0.0, 0.6])
    min_gap: List[float] = field(default_factory=lambda: [1.5, 3.5])  # m
    lc_speed_gain: List[float] = field(default_factory=lambda: [0.2, 5.0])
    lc_assertive: List[float] = field(default_factory=lambda: [0.5, 3.0])
    vehicle_length: List[float] = field(default_factory=lambda: [3.8, 5.4])  # m
    vehicle_width: List[float] = field(default_factory=lambda: [1.65, 2.0])  # m
    # SUMO run.
    step_length: float = 0.1  # s
    lanechange_duration: float = 3.0  # s
    time_to_teleport: float = 120.0  # s
    # Rollout cutting.
    hop: Optional[int] = None  # steps between window starts of one target (None: the rollout window)
    min_target_displacement: float = 2.0  # m over the target's current..future span; less is "target_stationary"
    max_speed: float = 60.0  # m/s; a larger step-to-step jump splits a track
    # Execution.
    num_workers: int = 2
    sumo_home: Optional[str] = None  # None: SUMO_HOME, the eclipse-sumo package, or PATH
    work_dir: Optional[str] = None  # keep SUMO's files under <work_dir>/<split>/<index> (None: temp dirs)
    progress: bool = True


CONFIG = SumoSourceConfig


def stable_seed(*parts: object) -> int:
    """A 31-bit seed from ``parts``, identical across processes and Python versions (unlike ``hash``)."""
    digest = hashlib.sha256("/".join(map(str, parts)).encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


@dataclass(frozen=True)
class NetworkJob:
    """Everything one worker needs to simulate one network (picklable)."""

    split: str
    index: int
    seed: int  # stable_seed(data seed, split, index)
    dt: float
    duration: float
    warmup: float
    max_speed: float
    network: NetworkSettings
    demand: DemandSettings
    drivers: DriverSettings
    simulation: SimulationSettings
    tools: SumoTools
    work_dir: Optional[str]


@dataclass
class NetworkResult:
    samples: list[RolloutSample]
    discards: DiscardCounter
    stats: dict


def simulate_network(job: NetworkJob, workdir: Path) -> tuple[Recording, dict]:
    """Generate, simulate and read one network in ``workdir``; returns its Recording and what was drawn."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(job.seed)
    netgen_seed, trips_seed, sumo_seed = (int(s) for s in rng.integers(0, 2**31 - 1, size=3))
    spec = sample_network(rng, job.network, netgen_seed)
    net = build_network(spec, workdir / "net.net.xml", job.tools)
    types = sample_driver_types(rng, job.drivers)
    vtypes = write_vtype_distribution(types, workdir / "drivers.add.xml")
    density = float(rng.uniform(*job.demand.insertion_density))
    end = job.warmup + job.duration
    trips = generate_trips(net, vtypes, workdir / "trips.rou.xml", end, density, job.demand, trips_seed, job.tools)
    fcd = run_sumo(net, trips, vtypes, workdir / "fcd.parquet", job.warmup, end, job.dt, sumo_seed,
                   job.simulation, job.tools)
    lanes = read_lanes(net)
    sizes = {t.id: (t.length, t.width) for t in types}
    recording, splits = read_fcd(fcd, job.dt, job.warmup, end, sizes, lanes, f"sumo/{job.split}/{job.index:03d}",
                                 job.max_speed)
    recording.validate()
    stats = {
        "network": asdict(spec),
        "insertion_density": density,
        "vehicles": len({a.split("#")[0] for a in recording.agent_ids}),
        "agents": recording.num_agents,
        "track_splits": splits,
        "lanes": len(lanes),
        "simulate_s": time.perf_counter() - t0,
    }
    return recording, stats


def _run_job(args: tuple[NetworkJob, RolloutSpec, Optional[int], float]) -> NetworkResult:
    """Worker entry point: simulate one network and cut its rollouts."""
    job, spec, hop, min_disp = args
    if job.work_dir is not None:
        workdir = Path(job.work_dir) / job.split / f"{job.index:03d}"
        workdir.mkdir(parents=True, exist_ok=True)
        recording, stats = simulate_network(job, workdir)
    else:
        with tempfile.TemporaryDirectory(prefix=f"sumo_{job.split}_{job.index:03d}_") as tmp:
            recording, stats = simulate_network(job, Path(tmp))
    t0 = time.perf_counter()
    discards = DiscardCounter()
    samples = list(cut_rollouts(recording, spec, discards, hop=hop, min_target_displacement=min_disp))
    stats["cut_s"] = time.perf_counter() - t0
    return NetworkResult(samples, discards, stats)


def _pairs(values, name: str, cast=float) -> tuple:
    values = tuple(cast(v) for v in values)
    if len(values) != 2:
        raise SumoConfigError(f"data.source.{name} must be a [lo, hi] pair, got {list(values)}")
    return values


class SumoSource:
    """Scenario source that simulates traffic with SUMO. See ``SumoSourceConfig`` for the settings."""

    splits: tuple[str, ...] = ("train", "val")

    def __init__(
        self,
        dt: float,
        train_networks: int = 12,
        val_networks: int = 4,
        duration: float = 240.0,
        warmup: float = 60.0,
        layouts: Sequence[str] = ("grid", "spider", "random"),
        junction_types: Sequence[str] = ("traffic_light", "priority", "right_before_left"),
        lane_numbers: Sequence[int] = (1, 3),
        edge_length: Sequence[float] = (100.0, 220.0),
        speed_limit: Sequence[float] = (11.1, 16.7),
        network_size: Sequence[int] = (3, 5),
        random_lane_fraction: float = 0.5,
        insertion_density: Sequence[float] = (150.0, 300.0),
        fringe_factor: float = 5.0,
        min_trip_distance: float = 250.0,
        num_driver_types: int = 60,
        car_follow_models: Sequence[str] = ("IDM", "IDM", "Krauss"),
        speed_factor: Sequence[float] = (0.7, 1.3),
        accel: Sequence[float] = (1.0, 4.0),
        decel: Sequence[float] = (2.5, 6.0),
        tau: Sequence[float] = (0.6, 2.5),
        sigma: Sequence[float] = (0.0, 0.6),
        min_gap: Sequence[float] = (1.5, 3.5),
        lc_speed_gain: Sequence[float] = (0.2, 5.0),
        lc_assertive: Sequence[float] = (0.5, 3.0),
        vehicle_length: Sequence[float] = (3.8, 5.4),
        vehicle_width: Sequence[float] = (1.65, 2.0),
        step_length: float = 0.1,
        lanechange_duration: float = 3.0,
        time_to_teleport: float = 120.0,
        hop: Optional[int] = None,
        min_target_displacement: float = 2.0,
        max_speed: float = 60.0,
        num_workers: int = 2,
        sumo_home: Optional[str] = None,
        work_dir: Optional[str] = None,
        progress: bool = True,
    ) -> None:
        try:
            self.network = NetworkSettings(
                layouts=tuple(str(v) for v in layouts),
                junction_types=tuple(str(v) for v in junction_types),
                lane_numbers=_pairs(lane_numbers, "lane_numbers", int),
                edge_length=_pairs(edge_length, "edge_length"),
                speed_limit=_pairs(speed_limit, "speed_limit"),
                network_size=_pairs(network_size, "network_size", int),
                random_lane_fraction=float(random_lane_fraction),
            )
            self.network.check()
            self.demand = DemandSettings(
                insertion_density=_pairs(insertion_density, "insertion_density"),
                fringe_factor=float(fringe_factor),
                min_trip_distance=float(min_trip_distance),
            )
            self.demand.check()
            self.drivers = DriverSettings(
                num_driver_types=int(num_driver_types),
                car_follow_models=tuple(str(v) for v in car_follow_models),
                **{
                    name: _pairs(value, name)
                    for name, value in dict(
                        speed_factor=speed_factor, accel=accel, decel=decel, tau=tau, sigma=sigma, min_gap=min_gap,
                        lc_speed_gain=lc_speed_gain, lc_assertive=lc_assertive, vehicle_length=vehicle_length,
                        vehicle_width=vehicle_width,
                    ).items()
                },
            )
            self.drivers.check()
        except SumoConfigError:
            raise
        except ValueError as e:
            raise SumoConfigError(f"data.source.{e}") from e
        self.simulation = SimulationSettings(
            step_length=float(step_length),
            lanechange_duration=float(lanechange_duration),
            time_to_teleport=float(time_to_teleport),
        )
        self.dt = float(dt)
        ratio = self.dt / self.simulation.step_length
        if not (self.dt > 0 and self.simulation.step_length > 0 and abs(ratio - round(ratio)) < 1e-6):
            raise SumoConfigError(
                f"data.source.dt={self.dt} must be a positive multiple of data.source.step_length="
                f"{self.simulation.step_length} (SUMO records fcd only at simulation steps)"
            )
        for name, value in (("train_networks", train_networks), ("val_networks", val_networks)):
            if int(value) < 1:
                raise SumoConfigError(f"data.source.{name} must be >= 1, got {value}")
        if not (duration > 0 and warmup >= 0):
            raise SumoConfigError(f"data.source.duration must be > 0 and warmup >= 0, got {duration}, {warmup}")
        if hop is not None and int(hop) < 1:
            raise SumoConfigError(f"data.source.hop must be >= 1 or null, got {hop}")
        self.num_networks = {"train": int(train_networks), "val": int(val_networks)}
        self.duration, self.warmup = float(duration), float(warmup)
        self.hop = None if hop is None else int(hop)
        self.min_target_displacement = float(min_target_displacement)
        self.max_speed = float(max_speed)
        self.num_workers = max(int(num_workers), 1)
        self.work_dir = None if work_dir is None else str(Path(work_dir).resolve())
        self.progress = bool(progress)
        self.sumo_home = sumo_home
        self._tools: SumoTools | None = None

    @property
    def tools(self) -> SumoTools:
        """The SUMO executables, looked up on first use (raises SimulatorNotFoundError with what to install)."""
        if self._tools is None:
            self._tools = find_tools(self.sumo_home)
        return self._tools

    def job(self, split: str, index: int, seed: int) -> NetworkJob:
        if split not in self.splits:
            raise DataSourceError(f"SUMO source has splits {self.splits}, not {split!r}")
        return NetworkJob(
            split=split,
            index=index,
            seed=stable_seed(seed, split, index),
            dt=self.dt,
            duration=self.duration,
            warmup=self.warmup,
            max_speed=self.max_speed,
            network=self.network,
            demand=self.demand,
            drivers=self.drivers,
            simulation=self.simulation,
            tools=self.tools,
            work_dir=self.work_dir,
        )

    def recording(self, split: str, index: int, seed: int) -> Recording:
        """The full recording of network ``index`` of ``split`` (for inspection and plots)."""
        job = self.job(split, index, seed)
        with tempfile.TemporaryDirectory(prefix=f"sumo_{split}_{index:03d}_") as tmp:
            return simulate_network(job, Path(tmp))[0]

    def rollouts(self, split: str, spec: RolloutSpec, discards: DiscardCounter, seed: int) -> Iterator[RolloutSample]:
        n = self.num_networks.get(split)
        if n is None:
            raise DataSourceError(f"SUMO source has splits {self.splits}, not {split!r}")
        window_s = spec.window * self.dt
        if window_s > self.duration:
            raise NoScenariosError(
                f"SUMO {split}: a rollout spans {spec.window} steps = {window_s:.1f} s (history {spec.history}, "
                f"steps {spec.steps}, stride {spec.stride}, future {spec.future} at dt {self.dt} s) but only "
                f"{self.duration:.1f} s are recorded per network. Raise data.source.duration or shorten "
                "data.history / data.future / data.steps."
            )
        jobs = [(self.job(split, i, seed), spec, self.hop, self.min_target_displacement) for i in range(n)]
        total, counts, t0 = 0, DiscardCounter(), time.perf_counter()
        agents, lanes = [], []
        bar = tqdm(total=n, desc=f"SUMO {split}", unit="net", disable=None if self.progress else True)
        workers = min(self.num_workers, n)
        pool = multiprocessing.get_context("spawn").Pool(workers) if workers > 1 else None
        try:
            results = pool.imap(_run_job, jobs) if pool is not None else map(_run_job, jobs)
            for result in results:  # imap keeps job order: deterministic output whatever finishes first
                counts.update(result.discards)
                for sample in result.samples:
                    agents.append(sample.num_agents)
                    lanes.append(int((sample.step_segments >= 0).sum(1).mean()))
                    total += 1
                    yield sample
                bar.update(1)
                bar.set_postfix(samples=total)
        finally:
            bar.close()
            if pool is not None:
                pool.terminate()
            discards.update(counts)
        if total == 0:
            raise NoScenariosError(
                f"SUMO {split}: {n} networks gave no rollout (discards: {counts.report()}). A rollout needs a "
                f"target tracked for {window_s:.1f} s. Raise data.source.duration ({self.duration:.0f} s) or "
                "data.source.insertion_density, lower data.source.min_target_displacement, or shorten "
                "data.history / data.future / data.steps."
            )
        log.info(
            "SUMO %s: %d rollouts from %d networks in %.1f s (mean %.1f agents, %.1f lane segments per step); "
            "discarded: %s", split, total, n, time.perf_counter() - t0, np.mean(agents), np.mean(lanes),
            counts.report(),
        )

    def fingerprint(self) -> dict:
        return {
            "source": "sumo",
            "sumo_version": self.tools.version,
            "dt": self.dt,
            "networks": dict(self.num_networks),
            "duration": self.duration,
            "warmup": self.warmup,
            "network": asdict(self.network),
            "demand": asdict(self.demand),
            "drivers": asdict(self.drivers),
            "simulation": asdict(self.simulation),
            "hop": self.hop,
            "min_target_displacement": self.min_target_displacement,
            "max_speed": self.max_speed,
        }
