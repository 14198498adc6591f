"""Shared fixtures: a small synthetic recording (agents on curved lanes) and the shared-data lookup."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from retrospect.data.scenario import LANE_ATTRIBUTES, AgentType, LaneMap, Recording

# One torch thread per test process (and its subprocesses): `pytest -n 2` already fills both cores, and
# oversubscribed OpenMP threads slow small kernels down by orders of magnitude.
os.environ.setdefault("OMP_NUM_THREADS", "1")
torch.set_num_threads(1)

SHARED_DATA = Path(os.environ.get("RETROSPECT_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))


def shared_path(*parts: str) -> Path:
    """A path under the shared data folder, or skip the test saying what is missing."""
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared data {p} is absent (set RETROSPECT_SHARED_DATA to the folder holding it)")
    return p


def make_recording(num_agents: int = 8, num_steps: int = 60, dt: float = 0.5, seed: int = 0,
                   gaps: bool = True) -> Recording:  # fmt: skip
    """Agents driving along arcs of different curvature and speed; a few tracks start late or end early."""
    rng = np.random.default_rng(seed)
    t = np.arange(num_steps) * dt
    pos = np.zeros((num_agents, num_steps, 2))
    yaw = np.zeros((num_agents, num_steps))
    valid = np.ones((num_agents, num_steps), bool)
    for a in range(num_agents):
        speed = rng.uniform(4, 12)
        curv = rng.uniform(-0.02, 0.02)
        start = rng.uniform(-30, 30, size=2)
        h0 = rng.uniform(-np.pi, np.pi)
        heading = h0 + curv * speed * t
        if abs(curv) > 1e-6:
            x = start[0] + (np.sin(heading) - np.sin(h0)) / curv
            y = start[1] - (np.cos(heading) - np.cos(h0)) / curv
        else:
            x = start[0] + speed * t * np.cos(h0)
            y = start[1] + speed * t * np.sin(h0)
        pos[a] = np.stack([x, y], -1)
        yaw[a] = heading
        if gaps and a % 3 == 2:
            valid[a, : num_steps // 3] = False
    vel = np.gradient(pos, dt, axis=1)
    pos[~valid] = 0
    yaw[~valid] = 0
    vel[~valid] = 0
    lanes = []
    for k in range(4):
        s = np.linspace(-100, 100, 41)
        offset = np.full_like(s, -20 + 13 * k)
        lanes.append(np.stack([s, offset], -1) if k % 2 == 0 else np.stack([offset, s], -1))  # alternate x / y roads
    attrs = np.zeros((len(lanes), len(LANE_ATTRIBUTES)), np.float32)
    attrs[:, 1] = 13.9
    return Recording(
        source_id=f"synthetic-{seed}",
        dt=dt,
        positions=pos.astype(np.float32),
        headings=yaw.astype(np.float32),
        velocities=vel.astype(np.float32),
        valid=valid,
        sizes=np.tile([[4.5, 1.9]], (num_agents, 1)).astype(np.float32),
        types=np.full(num_agents, int(AgentType.VEHICLE), np.int8),
        agent_ids=[f"veh{a}" for a in range(num_agents)],
        lanes=LaneMap(lanes, attrs, [f"lane{k}" for k in range(len(lanes))]),
    )


@pytest.fixture
def recording() -> Recording:
    return make_recording()


@pytest.fixture(scope="session")
def tiny_sumo(tmp_path_factory) -> list[str]:
    """Command-line overrides of a tiny SUMO data set (test_cli.TINY_SUMO) whose cache is built once per session,
    in this process: the commands of the tests that share it only load it (two jobs never build one cache at once)."""
    from retrospect.train import build_datamodule
    from test_cli import TINY_SUMO
    from test_config import compose_train

    overrides = [*TINY_SUMO, f"paths.cache_dir={tmp_path_factory.mktemp('tiny_sumo') / 'cache'}"]
    build_datamodule(compose_train(overrides).data).prepare_data()
    return overrides


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tests marked ``slow`` first: with ``-n 2`` a long one collected last would leave the other worker idle."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)  # stable: the rest keep their order
