"""Running SUMO and reading what it writes: tool lookup, subprocess calls, fcd parquet -> Recording, net ->
LaneMap."""

from __future__ import annotations

import functools
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retrospect.data.scenario import LANE_ATTRIBUTES, AgentType, LaneMap, Recording
from retrospect.errors import DataSourceError, SimulationFailedError, SimulatorNotFoundError

INSTALL_HINT = "install SUMO with `pip install eclipse-sumo sumolib` (or set SUMO_HOME / source.sumo_home)"


@dataclass(frozen=True)
class SumoTools:
    """Resolved SUMO executables. ``home`` is SUMO_HOME (holds ``tools/``); ``python`` runs randomTrips.py."""

    home: Path
    sumo: Path
    netgenerate: Path
    random_trips: Path
    python: Path

    @property
    def version(self) -> str:
        return sumo_version(self.sumo)


def _package_home() -> Path | None:
    """SUMO_HOME of the ``eclipse-sumo`` wheel, if installed."""
    try:
        import sumo  # the eclipse-sumo wheel
    except ImportError:
        return None
    home = getattr(sumo, "SUMO_HOME", None)
    return Path(home) if home else None


def _binary(home: Path | None, name: str) -> Path | None:
    if home is not None:
        for candidate in (home / "bin" / name, home / "bin" / f"{name}.exe"):
            if candidate.is_file() and os.access(candidate, os.X_OK):
                return candidate
    return None


def find_tools(sumo_home: str | None = None) -> SumoTools:
    """Locate sumo, netgenerate and randomTrips.py.

    Order: an explicit ``sumo_home`` (no fallback: a wrong explicit path is an error), the ``SUMO_HOME``
    environment variable, the ``eclipse-sumo`` Python package, then ``sumo`` on PATH (SUMO_HOME guessed from
    it).
    """
    if sumo_home:
        homes = [Path(sumo_home)]
    else:
        homes = [Path(os.environ["SUMO_HOME"])] if os.environ.get("SUMO_HOME") else []
        pkg = _package_home()
        if pkg is not None:
            homes.append(pkg)
        on_path = shutil.which("sumo")
        if on_path:
            # A real binary in <prefix>/bin: SUMO_HOME is <prefix> or <prefix>/share/sumo (distribution
            # packages).
            prefix = Path(on_path).resolve().parent.parent
            homes += [prefix, prefix / "share" / "sumo"]
    tried = []
    for home in homes:
        tried.append(str(home))
        sumo, netgen = _binary(home, "sumo"), _binary(home, "netgenerate")
        trips = home / "tools" / "randomTrips.py"
        if sumo is not None and netgen is not None and trips.is_file():
            return SumoTools(
                home=home, sumo=sumo, netgenerate=netgen, random_trips=trips, python=Path(sys.executable)
            )
    where = ", ".join(tried) if tried else "nowhere (no SUMO_HOME, no `sumo` package, no `sumo` on PATH)"
    raise SimulatorNotFoundError(
        "SUMO not found: need bin/sumo, bin/netgenerate and tools/randomTrips.py under SUMO_HOME; "
        f"looked in {where}. "
        f"To fix: {INSTALL_HINT}."
    )


@functools.lru_cache(maxsize=8)
def sumo_version(sumo: Path) -> str:
    """Version string of a sumo binary, e.g. ``1.28.0``."""
    out = subprocess.run([str(sumo), "--version"], capture_output=True, text=True, timeout=60, check=False)
    match = re.search(r"SUMO sumo (?:Version )?v?(\S+)", out.stdout)
    if out.returncode != 0 or match is None:
        raise SimulationFailedError(
            f"`{sumo} --version` failed (exit {out.returncode}); stderr: {out.stderr.strip()[-500:]!r}. "
            f"Reinstall: {INSTALL_HINT}."
        )
    return match.group(1)


def run_tool(cmd: list[str], cwd: Path, tools: SumoTools, timeout: float = 900.0) -> None:
    """Run one SUMO tool in ``cwd``; a non-zero exit raises SimulationFailedError with the command and stderr
    tail."""
    env = {**os.environ, "SUMO_HOME": str(tools.home)}
    name = Path(cmd[1] if cmd[0] == str(tools.python) else cmd[0]).name
    try:
        out = subprocess.run(
            cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
        )
    except FileNotFoundError as e:
        raise SimulatorNotFoundError(f"cannot execute {cmd[0]!r} ({e}). To fix: {INSTALL_HINT}.") from e
    except subprocess.TimeoutExpired as e:
        raise SimulationFailedError(
            f"{name} did not finish within {timeout:.0f} s in {cwd}\n  command: {shlex.join(cmd)}\n"
            "Reduce source.duration or the network size (source.network_size)."
        ) from e
    if out.returncode != 0:
        lines = (out.stderr.strip() or out.stdout.strip() or "(nothing)").splitlines()
        status = f"exit code {out.returncode}"
        if (
            out.returncode < 0
        ):  # killed by a signal: SUMO crashes (e.g. SIGSEGV on truncated XML) print nothing
            status += f" ({signal.Signals(-out.returncode).name}; check the input files for truncation)"
        tail = "\n    ".join(lines[-15:])
        raise SimulationFailedError(
            f"{name} failed with {status} in {cwd}\n  command: {shlex.join(cmd)}\n"
            f"  stderr (last lines):\n    {tail}"
        )


@dataclass(frozen=True)
class SimulationSettings:
    """How SUMO itself runs (not what it simulates)."""

    step_length: float  # s, integration step; the fcd period (the data dt) must be a multiple
    lanechange_duration: float  # s; >0 makes lane changes continuous instead of a one-step lateral jump
    time_to_teleport: float  # s stuck before SUMO removes a vehicle (removed, never teleported: no jumps)


def run_sumo(
    net: Path,
    trips: Path,
    vtypes: Path,
    fcd: Path,
    begin: float,
    end: float,
    period: float,
    seed: int,
    settings: SimulationSettings,
    tools: SumoTools,
) -> Path:
    """Simulate [0, end) s; write floating-car data every ``period`` s from ``begin`` to ``fcd`` (parquet)."""
    cmd = [
        str(tools.sumo),
        f"--net-file={net}",
        f"--route-files={trips}",
        f"--additional-files={vtypes}",
        "--begin=0",
        f"--end={end:.3f}",
        f"--step-length={settings.step_length}",
        f"--lanechange.duration={settings.lanechange_duration}",
        f"--time-to-teleport={settings.time_to_teleport:.1f}",
        "--time-to-teleport.remove",
        "--collision.action=remove",
        f"--device.fcd.begin={begin:.3f}",
        f"--device.fcd.period={period}",
        f"--fcd-output={fcd}",
        "--fcd-output.attributes=x,y,angle,type,speed",
        f"--seed={seed}",
        "--threads=1",  # single-threaded: bit-identical output for a seed
        "--no-step-log",
        "--no-warnings",
        "--duration-log.disable",
    ]
    run_tool(cmd, fcd.parent, tools)
    if not fcd.is_file():
        raise SimulationFailedError(
            f"sumo exited cleanly but wrote no fcd file {fcd}\n  command: {shlex.join(cmd)}"
        )
    return fcd


#: fcd columns needed, by short name (SUMO prefixes them with the element: ``timestep_time``, ``vehicle_x``).
FCD_COLUMNS = ("time", "id", "x", "y", "angle", "type", "speed")


def _fcd_frame(path: Path):
    import pandas as pd  # heavy import, only where fcd is read

    df = pd.read_parquet(path)
    short = {c: c.split("_", 1)[1] if c.startswith(("timestep_", "vehicle_")) else c for c in df.columns}
    df = df.rename(columns=short)
    missing = [c for c in FCD_COLUMNS if c not in df.columns]
    if missing:
        raise DataSourceError(
            f"fcd file {path} lacks columns {missing} (has {list(df.columns)}); SUMO's parquet fcd layout "
            "changed? Use eclipse-sumo>=1.20."
        )
    # Rows of a timestep without vehicles (if SUMO writes them) carry no id.
    return df.loc[df["id"].notna(), list(FCD_COLUMNS)]


#: Between a vehicle's id and the number of a later piece of its track in an agent id (``id#1``).
PIECE = "#"


def vehicle_of(agent_id: str) -> str:
    """The SUMO vehicle an agent of a recording is (a piece of)."""
    return agent_id.split(PIECE, 1)[0]


def read_fcd(
    path: Path,
    dt: float,
    begin: float,
    end: float,
    type_sizes: dict[str, tuple[float, float]],
    lanes: LaneMap,
    source_id: str,
    max_speed: float = 60.0,
) -> tuple[Recording, int, list[str]]:
    """fcd parquet -> Recording on the grid ``begin + k * dt`` (k < (end - begin) / dt).

    SUMO reports the front bumper and an angle in degrees clockwise from north; the recording holds the vehicle
    centre (front minus half the length along the heading) and yaw = radians(90 - angle), counter-clockwise from +x.
    A vehicle's rows are split into separate agents (``id#1``, ``id#2``...) wherever it is missing for a step or
    jumps further than ``max_speed * dt`` per step, so no track ever contains a jump. Returns the recording,
    the number of such splits, and each agent's vType (its hidden driver, in the recording's agent order).
    """
    df = _fcd_frame(path)
    num_steps = int(round((end - begin) / dt))
    t = df["time"].to_numpy(np.float64)
    k = np.rint((t - begin) / dt).astype(np.int64)
    off_grid = np.abs(t - begin - k * dt) > 1e-6
    if off_grid.any():
        raise DataSourceError(
            f"fcd file {path}: time {t[off_grid][0]} is not on the grid {begin} + k * {dt}; "
            "source.dt must be a multiple of source.step_length."
        )
    inside = (k >= 0) & (k < num_steps)
    df, k = df.loc[inside], k[inside]
    unknown = sorted(set(df["type"].unique()) - set(type_sizes))
    if unknown:
        raise DataSourceError(
            f"fcd file {path}: vehicle types {unknown[:5]} are not in the driver distribution"
        )

    vid = df["id"].astype(str).to_numpy()
    x, y = df["x"].to_numpy(np.float64), df["y"].to_numpy(np.float64)
    yaw = np.radians(90.0 - df["angle"].to_numpy(np.float64))
    speed = df["speed"].to_numpy(np.float64)
    vtype = df["type"].astype(str).to_numpy()
    lengths = np.array([type_sizes[v][0] for v in vtype])
    x, y = x - 0.5 * lengths * np.cos(yaw), y - 0.5 * lengths * np.sin(yaw)

    # Sort by (vehicle, step) to find gaps and jumps within each vehicle's rows.
    order = np.lexsort((k, vid))
    vid, k, x, y, yaw, speed, vtype = (a[order] for a in (vid, k, x, y, yaw, speed, vtype))
    new_vehicle = np.concatenate([[True], vid[1:] != vid[:-1]])
    dk = np.concatenate([[1], np.diff(k)])
    jump = (
        np.hypot(np.concatenate([[0.0], np.diff(x)]), np.concatenate([[0.0], np.diff(y)]))
        > max_speed * dt * dk
    )
    split = ~new_vehicle & ((dk != 1) | jump)
    if (~new_vehicle & (dk == 0)).any():
        raise DataSourceError(f"fcd file {path}: a vehicle appears twice in one timestep")
    segment = np.cumsum(new_vehicle | split) - 1  # agent index in (vehicle, piece) order
    starts = np.flatnonzero(new_vehicle | split)
    splits_so_far = np.cumsum(split)
    # Piece number within its vehicle: splits since the vehicle's first row (cumsum is non-decreasing).
    piece = splits_so_far - np.maximum.accumulate(np.where(new_vehicle, splits_so_far, 0))

    n_agents = int(segment[-1]) + 1 if len(segment) else 0
    # Agents in order of first appearance (then id), the natural order of a recording.
    first_k = np.full(n_agents, np.iinfo(np.int64).max)
    np.minimum.at(first_k, segment, k)
    agent_names = np.empty(n_agents, dtype=object)
    agent_names[segment[starts]] = [
        f"{v}{PIECE}{p}" if p else str(v) for v, p in zip(vid[starts], piece[starts], strict=True)
    ]
    agent_type = np.empty(n_agents, dtype=object)
    agent_type[segment[starts]] = vtype[starts]
    rank = np.lexsort((agent_names.astype(str), first_k))
    new_index = np.empty(n_agents, np.int64)
    new_index[rank] = np.arange(n_agents)
    a = new_index[segment]

    positions = np.zeros((n_agents, num_steps, 2), np.float32)
    headings = np.zeros((n_agents, num_steps), np.float32)
    velocities = np.zeros((n_agents, num_steps, 2), np.float32)
    valid = np.zeros((n_agents, num_steps), bool)
    positions[a, k] = np.stack([x, y], -1)
    headings[a, k] = np.arctan2(np.sin(yaw), np.cos(yaw))
    velocities[a, k] = np.stack([speed * np.cos(yaw), speed * np.sin(yaw)], -1)
    valid[a, k] = True
    sizes = np.array([type_sizes[agent_type[i]] for i in rank], np.float32).reshape(n_agents, 2)
    recording = Recording(
        source_id=source_id,
        dt=dt,
        positions=positions,
        headings=headings,
        velocities=velocities,
        valid=valid,
        sizes=sizes,
        types=np.full(n_agents, int(AgentType.VEHICLE), np.int8),
        agent_ids=[str(agent_names[i]) for i in rank],
        lanes=lanes,
    )
    return recording, int(split.sum()), [str(agent_type[i]) for i in rank]


_TURN = {"l": 1.0, "L": 1.0, "r": -1.0, "R": -1.0, "s": 0.0}


def read_lanes(net_path: Path) -> LaneMap:
    """Every car lane of a SUMO net (internal junction lanes included) as a LaneMap.

    is_intersection: the lane is internal (inside a junction); speed_limit: the lane's speed in m/s;
    turn_direction: for internal lanes the direction of the connection they realise (l/L left 1, r/R right -1,
    s straight 0), 0 for normal lanes and unknown directions. Lanes closed to passenger cars are not road for
    them
    and are left out.
    """
    import sumolib  # heavy import, only where nets are read

    try:
        net = sumolib.net.readNet(str(net_path), withInternal=True)
    except Exception as e:  # sumolib raises bare SAX/Key errors on a broken net
        raise DataSourceError(f"cannot read SUMO net {net_path}: {type(e).__name__}: {e}") from e
    centerlines, attributes, ids = [], [], []
    for edge in net.getEdges(withInternal=True):
        internal = edge.getFunction() == "internal"
        if edge.getFunction() not in ("", "normal", "internal"):
            continue  # walking areas, crossings
        for lane in edge.getLanes():
            if not lane.allows("passenger"):
                continue
            shape = np.asarray(lane.getShape(), np.float64)[:, :2]
            if len(shape) == 1:
                shape = np.repeat(shape, 2, axis=0)
            turn = 0.0
            if internal:
                out = lane.getOutgoing()
                turn = _TURN.get(out[0].getDirection(), 0.0) if out else 0.0
            centerlines.append(shape)
            attributes.append([float(internal), float(lane.getSpeed()), turn])
            ids.append(lane.getID())
    attrs = np.asarray(attributes, np.float32).reshape(-1, len(LANE_ATTRIBUTES))
    return LaneMap(centerlines, attrs, ids)
