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
import typing
from collections import Counter
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, List, Optional, TypeVar

import numpy as np
from omegaconf import MISSING
from tqdm import tqdm

from retrospect.config.options import options_config
from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec, cut_rollouts
from retrospect.data.scenario import Recording
from retrospect.data.sources.bad_input import BadInputPolicy
from retrospect.data.sources.base import plausible_recording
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
    vehicle_of,
)
from retrospect.errors import DataSourceError, NoScenariosError

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger(__name__)
S = TypeVar("S")


class SumoConfigError(DataSourceError, ValueError):
    """A SUMO source setting is out of range or inconsistent."""


#: Defaults of the list-valued settings of ``SumoSourceConfig``. (lo, hi) pairs are ranges drawn from uniformly, per
#: network (network, demand) or per driver type (traits).
RANGES: dict[str, tuple] = dict(
    layouts=("grid", "spider", "random"),
    junction_types=("traffic_light", "priority", "right_before_left"),
    lane_numbers=(1, 3),
    edge_length=(100.0, 220.0),  # m
    speed_limit=(11.1, 16.7),  # m/s (40-60 km/h)
    network_size=(3, 4),  # see NetworkSpec.size
    insertion_density=(400.0, 800.0),  # vehicles / h / km of road
    car_follow_models=("IDM", "IDM", "Krauss"),  # SUMO's IDM ignores sigma; Krauss drivers carry the imperfection
    speed_factor=(0.7, 1.3),  # x speed limit
    accel=(1.0, 4.0),  # m/s^2
    decel=(2.5, 6.0),  # m/s^2
    tau=(0.6, 2.5),  # s, time headway
    sigma=(0.0, 0.6),  # imperfection
    min_gap=(1.5, 3.5),  # m
    lc_speed_gain=(0.2, 5.0),  # lane-change eagerness for speed
    lc_assertive=(0.5, 3.0),  # accepted gap size
    vehicle_length=(3.8, 5.4),  # m
    vehicle_width=(1.65, 2.0),  # m
)


def _range(name: str):
    return field(default_factory=lambda: list(RANGES[name]))


@dataclass
class SumoSourceConfig:
    """Schema of ``data.source`` for SUMO (the defaults are the 2 Hz profile of conf/data/sumo.yaml)."""

    _target_: str = "retrospect.data.sources.sumo.source.SumoSource"
    dt: float = MISSING  # s between recorded steps (= fcd period); conf files set ${..dt}
    train_networks: int = 32
    val_networks: int = 10
    duration: float = 40.0  # s recorded per network, after the warm-up
    warmup: float = 60.0  # s simulated before recording starts, so the network is full of traffic
    # Road networks (netgenerate).
    layouts: List[str] = _range("layouts")
    junction_types: List[str] = _range("junction_types")
    lane_numbers: List[int] = _range("lane_numbers")
    edge_length: List[float] = _range("edge_length")
    speed_limit: List[float] = _range("speed_limit")
    network_size: List[int] = _range("network_size")
    random_lane_fraction: float = 0.5  # share of networks whose edges get 1..lanes lanes at random
    # Demand (randomTrips.py).
    insertion_density: List[float] = _range("insertion_density")
    fringe_factor: float = 5.0  # weight of fringe edges as trip ends
    min_trip_distance: float = 250.0  # m
    # Hidden driver traits (one vTypeDistribution per network).
    num_driver_types: int = 60
    car_follow_models: List[str] = _range("car_follow_models")
    speed_factor: List[float] = _range("speed_factor")
    accel: List[float] = _range("accel")
    decel: List[float] = _range("decel")
    tau: List[float] = _range("tau")
    sigma: List[float] = _range("sigma")
    min_gap: List[float] = _range("min_gap")
    lc_speed_gain: List[float] = _range("lc_speed_gain")
    lc_assertive: List[float] = _range("lc_assertive")
    vehicle_length: List[float] = _range("vehicle_length")
    vehicle_width: List[float] = _range("vehicle_width")
    # SUMO run.
    step_length: float = 0.1  # s
    lanechange_duration: float = 3.0  # s
    time_to_teleport: float = 120.0  # s
    # Rollout cutting.
    hop: Optional[int] = None  # steps between window starts of one target (None: the rollout window)
    min_target_displacement: float = 2.0  # m over the target's current..future span; less is "target_stationary"
    max_speed: float = 60.0  # m/s; a larger step-to-step jump splits a track
    # Execution.
    num_workers: int = 2  # processes, one network each at a time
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


def simulate_network(job: NetworkJob) -> tuple[Recording, dict]:
    """Generate, simulate and read one network; returns its Recording and what was drawn.

    SUMO's files go to a temporary directory, or stay in ``<work_dir>/<split>/<index>`` when ``job.work_dir``
    is set.
    """
    if job.work_dir is not None:
        workdir = Path(job.work_dir) / job.split / f"{job.index:03d}"
        workdir.mkdir(parents=True, exist_ok=True)
        return _simulate_in(job, workdir)
    with tempfile.TemporaryDirectory(prefix=f"sumo_{job.split}_{job.index:03d}_") as tmp:
        return _simulate_in(job, Path(tmp))


def _simulate_in(job: NetworkJob, workdir: Path) -> tuple[Recording, dict]:
    t0 = time.perf_counter()
    rng = np.random.default_rng(job.seed)
    netgen_seed, trips_seed, sumo_seed = (int(s) for s in rng.integers(0, 2**31 - 1, size=3))
    spec = sample_network(rng, job.network, netgen_seed)
    net = build_network(spec, workdir / "net.net.xml", job.tools)
    types = sample_driver_types(rng, job.drivers)
    vtypes = write_vtype_distribution(types, workdir / "drivers.add.xml")
    density = float(rng.uniform(*job.demand.insertion_density))
    end = job.warmup + job.duration
    trips = generate_trips(
        net, vtypes, workdir / "trips.rou.xml", end, density, job.demand, trips_seed, job.tools
    )
    fcd = run_sumo(
        net,
        trips,
        vtypes,
        workdir / "fcd.parquet",
        job.warmup,
        end,
        job.dt,
        sumo_seed,
        job.simulation,
        job.tools,
    )
    lanes = read_lanes(net)
    sizes = {t.id: (t.length, t.width) for t in types}
    recording, splits, agent_types = read_fcd(
        fcd, job.dt, job.warmup, end, sizes, lanes, f"sumo/{job.split}/{job.index:03d}", job.max_speed
    )
    recording.validate()
    by_id = {t.id: t for t in types}
    stats = {
        "drivers": dict(zip(recording.agent_ids, (by_id[t] for t in agent_types), strict=True)),
        "network": asdict(spec),
        "insertion_density": density,
        "vehicles": len({vehicle_of(a) for a in recording.agent_ids}),
        "agents": recording.num_agents,
        "track_splits": splits,
        "lanes": len(lanes),
        "simulate_s": time.perf_counter() - t0,
    }
    return recording, stats


def _run_job(args: tuple[NetworkJob, RolloutSpec, Optional[int], float]) -> NetworkResult:
    """Worker entry point: simulate one network and cut its rollouts."""
    job, spec, hop, min_disp = args
    recording, stats = simulate_network(job)
    t0 = time.perf_counter()
    discards = DiscardCounter()
    # Simulated tracks go through the same plausibility check as recorded ones; one that fails is a bug, never
    # dropped silently: the error names the network (split, index) and the vehicle.
    where = f"SUMO network {job.split}/{job.index:03d} (seed {job.seed})"
    recording, _ = plausible_recording(recording, [], BadInputPolicy.error, discards, where)
    samples = list(cut_rollouts(recording, spec, discards, hop=hop, min_target_displacement=min_disp))
    stats["cut_s"] = time.perf_counter() - t0
    return NetworkResult(samples, discards, stats)


@contextmanager
def _in_order(workers: int, jobs: int) -> Iterator[Callable]:
    """``map`` over networks, in job order: in ``min(workers, jobs)`` processes where that is more than one."""
    workers = min(workers, jobs)
    if workers <= 1:
        yield map
        return
    pool = _pool_context().Pool(workers)
    try:
        yield pool.imap
    finally:
        pool.terminate()


def _pool_context():
    """fork where the OS has it: workers only run numpy and SUMO subprocesses, and unlike spawn it needs no
    ``if __name__ == "__main__"`` guard in the calling script."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def settings_from(group: type[S], cfg: SumoSourceConfig) -> S:
    """A settings group (the part of the config one stage of the pipeline reads) with its fields taken from ``cfg``
    by name, in the group's types: lists as tuples, ``(lo, hi)`` pairs checked to be pairs."""
    hints = typing.get_type_hints(group)
    values = {}
    for f in fields(group):
        value, hint = getattr(cfg, f.name), hints[f.name]
        args = typing.get_args(hint)
        if args and args[-1] is Ellipsis:  # tuple[str, ...]
            values[f.name] = tuple(args[0](v) for v in value)
        elif args:  # a (lo, hi) pair
            values[f.name] = _pairs(value, f.name, args[0])
        else:
            values[f.name] = hint(value)
    return group(**values)


def _pairs(values, name: str, cast=float) -> tuple:
    values = tuple(cast(v) for v in values)
    if len(values) != 2:
        raise SumoConfigError(f"data.source.{name} must be a [lo, hi] pair, got {list(values)}")
    return values


class SumoSource:
    """Scenario source that simulates traffic with SUMO. See ``SumoSourceConfig`` for the settings."""

    Config = SumoSourceConfig
    splits: tuple[str, ...] = ("train", "val")

    def __init__(self, config: SumoSourceConfig | None = None, /, **options: Any) -> None:
        """From a ``SumoSourceConfig`` or, as Hydra instantiates ``data.source``, from its fields as keywords."""
        cfg = self.config = options_config(SumoSourceConfig, config, options, "data.source.")
        try:
            self.network = settings_from(NetworkSettings, cfg)
            self.network.check()
            self.demand = settings_from(DemandSettings, cfg)
            self.demand.check()
            self.drivers = settings_from(DriverSettings, cfg)
            self.drivers.check()
        except SumoConfigError:
            raise
        except ValueError as e:
            raise SumoConfigError(f"data.source.{e}") from e
        self.simulation = settings_from(SimulationSettings, cfg)
        self.dt = float(cfg.dt)
        ratio = self.dt / self.simulation.step_length
        if not (self.dt > 0 and self.simulation.step_length > 0 and abs(ratio - round(ratio)) < 1e-6):
            raise SumoConfigError(
                f"data.source.dt={self.dt} must be a positive multiple of data.source.step_length="
                f"{self.simulation.step_length} (SUMO records fcd only at simulation steps)"
            )
        for name in ("train_networks", "val_networks"):
            if int(getattr(cfg, name)) < 1:
                raise SumoConfigError(f"data.source.{name} must be >= 1, got {getattr(cfg, name)}")
        if not (cfg.duration > 0 and cfg.warmup >= 0):
            raise SumoConfigError(
                f"data.source.duration must be > 0 and warmup >= 0, got {cfg.duration}, {cfg.warmup}"
            )
        if cfg.hop is not None and int(cfg.hop) < 1:
            raise SumoConfigError(f"data.source.hop must be >= 1 or null, got {cfg.hop}")
        self.num_networks = {"train": int(cfg.train_networks), "val": int(cfg.val_networks)}
        self.duration, self.warmup = float(cfg.duration), float(cfg.warmup)
        self.hop = None if cfg.hop is None else int(cfg.hop)
        self.min_target_displacement = float(cfg.min_target_displacement)
        self.max_speed = float(cfg.max_speed)
        self.num_workers = max(int(cfg.num_workers), 1)
        self.work_dir = None if cfg.work_dir is None else str(Path(cfg.work_dir).resolve())
        self.progress = bool(cfg.progress)
        self.sumo_home = cfg.sumo_home
        self._tools: SumoTools | None = None
        #: per split being generated: networks simulated and tracks split at teleports (reset by ``rollouts``)
        self.stats: Counter = Counter()

    @property
    def tools(self) -> SumoTools:
        """The SUMO executables, looked up on first use (SimulatorNotFoundError says what to install)."""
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
        return simulate_network(self.job(split, index, seed))[0]

    def hidden_drivers(self, split: str, seed: int) -> pd.DataFrame:
        """The hidden driver of every agent of ``split``, which the model never sees: one row per agent, indexed by
        its scenario id (``sumo/<split>/<network>/<agent>``, a sample's ``source_id`` before ``@``), with its
        recording, vehicle (an agent may be a piece of a vehicle's track), vType, car-following model and traits.
        SUMO draws a vehicle's type as it inserts it, so the networks are simulated again (same seeds: the same
        tracks as the cache's)."""
        import pandas as pd  # heavy import, only where the drivers are asked for

        n = self.num_networks.get(split)
        if n is None:
            raise DataSourceError(f"SUMO source has splits {self.splits}, not {split!r}")
        rows = []
        with _in_order(self.num_workers, n) as imap:
            for recording, stats in imap(simulate_network, [self.job(split, i, seed) for i in range(n)]):
                for agent, driver in stats["drivers"].items():
                    rows.append({"agent": f"{recording.source_id}/{agent}", "recording": recording.source_id,
                                 "vehicle": f"{recording.source_id}/{vehicle_of(agent)}", **asdict(driver)})
        return pd.DataFrame(rows).rename(columns={"id": "driver"}).set_index("agent")

    def rollouts(
        self, split: str, spec: RolloutSpec, discards: DiscardCounter, seed: int
    ) -> Iterator[RolloutSample]:
        n = self.num_networks.get(split)
        if n is None:
            raise DataSourceError(f"SUMO source has splits {self.splits}, not {split!r}")
        window_s = spec.window * self.dt
        if window_s > self.duration:
            raise NoScenariosError(
                f"SUMO {split}: a rollout spans {spec.window} steps = {window_s:.1f} s (history "
                f"{spec.history}, steps {spec.steps}, stride {spec.stride}, future {spec.future} at dt "
                f"{self.dt} s) but only {self.duration:.1f} s are recorded per network. Raise "
                "data.source.duration or shorten data.history / data.future / data.steps."
            )
        jobs = [(self.job(split, i, seed), spec, self.hop, self.min_target_displacement) for i in range(n)]
        self.stats.clear()
        total, counts, t0 = 0, DiscardCounter(), time.perf_counter()
        agents, lanes = [], []
        bar = tqdm(total=n, desc=f"SUMO {split}", unit="net", disable=None if self.progress else True)
        try:
            with _in_order(self.num_workers, n) as imap:
                for result in imap(_run_job, jobs):  # in job order: deterministic output whatever finishes first
                    counts.update(result.discards)
                    self.stats["networks"] += 1
                    self.stats["track_splits"] += int(result.stats["track_splits"])
                    for sample in result.samples:
                        agents.append(sample.num_agents)
                        lanes.append(float((sample.step_segments >= 0).sum(1).mean()))
                        total += 1
                        yield sample
                    bar.update(1)
                    bar.set_postfix(samples=total)
        finally:
            bar.close()
            discards.update(counts)
        if total == 0:
            raise NoScenariosError(
                f"SUMO {split}: {n} networks gave no rollout (discards: {counts.report()}). A rollout needs "
                f"a target tracked for {window_s:.1f} s. Raise data.source.duration ({self.duration:.0f} s) "
                "or data.source.insertion_density, lower data.source.min_target_displacement, or shorten "
                "data.history / data.future / data.steps."
            )
        log.info(
            "SUMO %s: %d rollouts from %d networks in %.1f s (mean %.1f agents, %.1f lane segments per "
            "step); discarded: %s",
            split,
            total,
            n,
            time.perf_counter() - t0,
            np.mean(agents),
            np.mean(lanes),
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
