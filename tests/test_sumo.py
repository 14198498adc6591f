"""SUMO source: tiny end-to-end generations (a few seconds of SUMO each), the fcd/net readers and every error
path."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from retrospect.data.lanes import resample_polyline
from retrospect.data.rollout import DiscardCounter, RolloutSpec
from retrospect.data.scenario import AgentType, LaneMap
from retrospect.data.sources.sumo import simulate
from retrospect.data.sources.sumo import source as sumo_source
from retrospect.data.sources.sumo.network import NetworkSpec, build_network
from retrospect.data.sources.sumo.simulate import (
    SimulationSettings,
    find_tools,
    read_fcd,
    read_lanes,
    run_sumo,
)
from retrospect.data.sources.sumo.source import RANGES, SumoConfigError, SumoSource, SumoSourceConfig
from retrospect.errors import ConfigValueError, NoScenariosError, SimulationFailedError, SimulatorNotFoundError

CONF = Path(__file__).resolve().parents[1] / "conf"

# A 2-3 junction grid with signals, 60 s recorded after 30 s of warm-up: ~1 s of SUMO per network.
TINY = dict(
    dt=0.5,
    train_networks=2,
    val_networks=1,
    duration=60.0,
    warmup=30.0,
    layouts=["grid"],
    junction_types=["traffic_light"],
    lane_numbers=[1, 2],
    edge_length=[80.0, 120.0],
    network_size=[2, 3],
    insertion_density=[600.0, 900.0],
    min_trip_distance=100.0,
    num_driver_types=10,
    num_workers=1,
    progress=False,
)
SPEC = RolloutSpec(history=4, future=6, steps=3, stride=1, agent_radius=60.0, max_agents=16, lane_radius=30.0,
                   max_lanes=40)  # fmt: skip


def generate(split: str = "train", seed: int = 0, **overrides):
    discards = DiscardCounter()
    samples = list(SumoSource(**{**TINY, **overrides}).rollouts(split, SPEC, discards, seed=seed))
    return samples, discards


def assert_same(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.source_id == y.source_id
        for f in (
            "tracks",
            "valid",
            "sizes",
            "types",
            "segments",
            "segment_attributes",
            "step_segments",
            "poses",
            "origin",
        ):
            np.testing.assert_array_equal(getattr(x, f), getattr(y, f), err_msg=f"{x.source_id}: {f}")


@pytest.fixture(scope="module")
def train():
    return generate("train")


def test_generation_yields_valid_rollouts(train):
    samples, discards = train
    assert len(samples) >= 20, discards.report()
    w, r = SPEC.window, SPEC.steps
    for s in samples:
        a = s.num_agents
        assert 1 <= a <= SPEC.max_agents
        assert s.tracks.shape == (a, w, 5) and s.tracks.dtype == np.float32
        assert s.valid.shape == (a, w) and s.valid.dtype == bool
        assert s.sizes.shape == (a, 2) and s.types.shape == (a,)
        assert (s.types == int(AgentType.VEHICLE)).all()
        lo, hi = RANGES["vehicle_length"]
        assert ((s.sizes[:, 0] >= lo - 1e-3) & (s.sizes[:, 0] <= hi + 1e-3)).all()
        # SUMO tracks are contiguous and windows start at the track start: the target is there for the whole
        # window.
        assert s.valid[0].all()
        np.testing.assert_allclose(s.poses[0], 0.0, atol=1e-5)  # rollout frame = target pose at step 0
        assert s.poses.shape == (r, 3) and s.origin.shape == (3,)
        # Lanes: every step sees lane segments, indices point into the pooled segments.
        lp = s.segments.shape[0]
        assert s.segments.shape == (lp, SPEC.lane_points, 2) and s.segment_attributes.shape == (lp, 3)
        assert s.step_segments.shape == (r, SPEC.max_lanes)
        assert (s.step_segments[:, 0] >= 0).all() and s.step_segments.max() < lp
        # Agents: each came within the radius of the target at some history/current point.
        hist = np.zeros(w, bool)
        for k in range(r):
            c = SPEC.current_index(k)
            hist[c - SPEC.history : c + 1] = True
        d = np.linalg.norm(s.tracks[:, :, :2] - s.tracks[:1, :, :2], axis=-1)
        d = np.where(s.valid & hist[None], d, np.inf).min(1)
        assert (d[1:] <= SPEC.agent_radius + 1e-3).all()
        # The target moves at least min_target_displacement over the current..future span.
        p = s.tracks[0, SPEC.history :, :2]
        assert np.linalg.norm(p[-1] - p[0]) >= 2.0 - 1e-4
    # Lanes carry real attributes: junction lanes, positive speed limits, left and right turns.
    attrs = np.concatenate([s.segment_attributes for s in samples])
    assert set(np.unique(attrs[:, 0])) == {0.0, 1.0}
    assert (attrs[:, 1] > 0).all()
    assert {-1.0, 1.0} <= set(np.unique(attrs[:, 2]))
    # Crowded enough to be interesting, and whatever was dropped is counted.
    assert np.mean([s.num_agents for s in samples]) > 3
    assert sum(discards.values()) > 0 and set(discards) <= {
        "target_stationary",
        "track_shorter_than_window",
        "target_not_tracked",
        "too_short",
    }


def test_same_seed_same_arrays_also_in_parallel(train):
    # Two worker processes must give the single-process output, in the same order.
    again, discards = generate("train", num_workers=2)
    assert_same(train[0], again)
    assert discards == train[1]


def test_splits_and_seeds_give_different_networks(train):
    val, _ = generate("val")
    other, _ = generate("train", seed=1, train_networks=1)
    for samples in (val, other):
        assert len(samples) > 0
        assert not np.array_equal(samples[0].origin, train[0][0].origin)
    assert {s.source_id.split("/")[1] for s in val} == {"val"}
    job = SumoSource(**TINY).job
    seeds = {job(split, i, 0).seed for split in ("train", "val") for i in range(3)}
    assert len(seeds) == 6


def test_recording_is_valid_and_physical():
    rec = SumoSource(**TINY).recording("train", 0, seed=0)
    rec.validate()
    assert rec.num_steps == int(TINY["duration"] / TINY["dt"]) and rec.dt == TINY["dt"]
    assert len(set(rec.agent_ids)) == rec.num_agents > 10
    assert not rec.positions[~rec.valid].any()
    # Heading agrees with the direction of motion; velocity with the displacement.
    both = rec.valid[:, 1:] & rec.valid[:, :-1]
    step = np.diff(rec.positions.astype(np.float64), axis=1)
    moving = both & (np.linalg.norm(step, axis=-1) > 2.0)
    assert moving.sum() > 100
    motion = np.arctan2(step[..., 1], step[..., 0])[moving]
    err = np.abs((motion - rec.headings[:, :-1][moving] + np.pi) % (2 * np.pi) - np.pi)
    assert np.median(err) < np.radians(2) and np.percentile(err, 90) < np.radians(15)
    mean_v = 0.5 * (rec.velocities[:, 1:] + rec.velocities[:, :-1])[moving]
    assert np.median(np.linalg.norm(step[moving] / rec.dt - mean_v, axis=-1)) < 0.5
    # Vehicles keep to the lanes (centre within a lane width of a centerline point).
    pts = np.concatenate([resample_polyline(np.asarray(c, np.float64), 0.5) for c in rec.lanes.centerlines])
    sample = rec.positions[rec.valid][::25]
    dist = np.sqrt(((sample[:, None] - pts[None]) ** 2).sum(-1)).min(1)
    assert np.median(dist) < 1.0 and dist.max() < 5.0


def test_read_fcd_converts_angles_centres_and_splits_gaps(tmp_path):
    # Vehicle a drives east (SUMO angle 90), vehicle b north (angle 0) and vanishes for a step, then
    # reappears.
    rows = [(t, "a", 10.0 + 5 * t, 0.0, 90.0, "car", 10.0) for t in (0.0, 0.5, 1.0, 1.5)]
    rows += [(t, "b", 0.0, 4.0 * t, 0.0, "car", 8.0) for t in (0.5, 1.0, 2.0)]
    # Vehicle c heads south, then jumps 200 m within one step (never physical): split as well.
    rows += [(2.0, "c", 0.0, 500.0, 180.0, "car", 0.0), (2.5, "c", 0.0, 300.0, 180.0, "car", 2.0)]
    rows += [(3.0, "c", 0.0, 299.0, 180.0, "car", 2.0)]  # at the end time: outside the grid
    df = pd.DataFrame(rows, columns=["timestep_time", "vehicle_id", "vehicle_x", "vehicle_y", "vehicle_angle",
                                     "vehicle_type", "vehicle_speed"])  # fmt: skip
    df.to_parquet(tmp_path / "fcd.parquet")
    rec, splits, _ = read_fcd(tmp_path / "fcd.parquet", 0.5, 0.0, 3.0, {"car": (4.0, 1.8)}, LaneMap.empty(), "t")
    rec.validate()
    assert splits == 2
    assert rec.agent_ids == [
        "a",
        "b",
        "b#1",
        "c",
        "c#1",
    ]  # by first appearance (then id); split at gap and jump
    assert rec.valid.tolist() == [
        [True, True, True, True, False, False],
        [False, True, True, False, False, False],
        [False, False, False, False, True, False],
        [False, False, False, False, True, False],
        [False, False, False, False, False, True],
    ]
    # Front bumper -> centre, half a length behind along the heading; yaw counter-clockwise from +x.
    np.testing.assert_allclose(
        rec.positions[0, :4], [[8.0, 0.0], [10.5, 0.0], [13.0, 0.0], [15.5, 0.0]], atol=1e-5
    )
    np.testing.assert_allclose(rec.headings[0, :4], 0.0, atol=1e-6)
    np.testing.assert_allclose(rec.velocities[0, 0], [10.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(rec.positions[1, 1], [0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(rec.headings[1, 1], np.pi / 2, atol=1e-6)
    np.testing.assert_allclose(rec.velocities[1, 1], [0.0, 8.0], atol=1e-5)
    np.testing.assert_allclose(rec.headings[3, 4], -np.pi / 2, atol=1e-6)  # south
    np.testing.assert_allclose(rec.positions[3, 4], [0.0, 502.0], atol=1e-4)
    np.testing.assert_allclose(rec.positions[4, 5], [0.0, 302.0], atol=1e-4)
    assert not rec.positions[~rec.valid].any()
    np.testing.assert_allclose(rec.sizes, [[4.0, 1.8]] * 5)


@pytest.mark.parametrize("layout,junction", [("spider", "priority"), ("random", "right_before_left")])
def test_other_layouts_build_networks_with_lanes(tmp_path, layout, junction):
    spec = NetworkSpec(layout=layout, junction_type=junction, lanes=2, random_lanes=True, edge_length=120.0,
                       speed_limit=13.9, size=3, arms=5, seed=3)  # fmt: skip
    lanes = read_lanes(build_network(spec, tmp_path / "net.net.xml", find_tools()))
    lanes.validate("test")
    assert len(lanes) > 20
    assert 0 < lanes.attributes[:, 0].sum() < len(lanes)  # junction and road lanes
    np.testing.assert_allclose(lanes.attributes[lanes.attributes[:, 0] == 0, 1], 13.9, atol=0.01)


def test_missing_sumo_raises_with_install_hint(monkeypatch):
    monkeypatch.delenv("SUMO_HOME", raising=False)
    monkeypatch.setattr(simulate, "_package_home", lambda: None)
    monkeypatch.setattr(simulate.shutil, "which", lambda name: None)
    with pytest.raises(SimulatorNotFoundError, match="pip install eclipse-sumo sumolib"):
        next(SumoSource(**TINY).rollouts("train", SPEC, DiscardCounter(), seed=0))
    monkeypatch.undo()
    with pytest.raises(SimulatorNotFoundError, match="/nonexistent/sumo"):
        find_tools("/nonexistent/sumo")


def test_failing_sumo_reports_command_and_stderr(tmp_path):
    tools = find_tools()
    (tmp_path / "net.net.xml").write_text("this is not a SUMO network")
    (tmp_path / "trips.xml").write_text("<routes/>")
    (tmp_path / "types.xml").write_text("<additional/>")
    with pytest.raises(SimulationFailedError) as info:
        files = [tmp_path / n for n in ("net.net.xml", "trips.xml", "types.xml", "fcd.parquet")]
        run_sumo(*files, 0.0, 10.0, 0.5, 0, SimulationSettings(0.1, 3.0, 120.0), tools)
    msg = str(info.value)
    assert "sumo failed with exit code" in msg and "--net-file=" in msg and "net.net.xml" in msg
    assert "Error: invalid document structure" in msg  # SUMO's own message from stderr


def test_failing_tool_inside_generation_propagates(monkeypatch):
    def corrupt_network(spec, out, tools):
        out.write_text("this is not a SUMO network")
        return out

    monkeypatch.setattr(sumo_source, "build_network", corrupt_network)
    with pytest.raises(SimulationFailedError, match="randomTrips.py failed"):
        generate("val")


def test_impossible_configs_raise_no_scenarios():
    # Future longer than what is recorded: refused before simulating, naming the settings to change.
    with pytest.raises(NoScenariosError, match="data.source.duration"):
        next(SumoSource(**{**TINY, "duration": 5.0}).rollouts("train", SPEC, DiscardCounter(), seed=0))
    # Every target filtered out after simulating: the discards say why.
    discards = DiscardCounter()
    with pytest.raises(NoScenariosError, match="target_stationary"):
        list(
            SumoSource(**{**TINY, "val_networks": 1, "min_target_displacement": 1e4}).rollouts(
                "val", SPEC, discards, seed=0
            )
        )
    assert discards["target_stationary"] > 0


@pytest.mark.parametrize("bad", [{"layouts": ["hexagon"]}, {"dt": 0.25}, {"tau": [2.0, 1.0]},
                                 {"car_follow_models": ["Magic"]}, {"train_networks": 0}])  # fmt: skip
def test_bad_settings_fail_at_construction(bad):
    with pytest.raises(SumoConfigError, match="data.source"):
        SumoSource(**{**TINY, **bad})


def test_source_is_built_from_its_config_or_its_fields():
    """The options are declared once, in SumoSourceConfig: the keyword form (Hydra's) builds the same source."""
    by_config = SumoSource(SumoSourceConfig(**TINY))
    by_keywords = SumoSource(**TINY)
    assert by_config.config == by_keywords.config
    assert (by_config.network, by_config.drivers, by_config.num_networks) == (
        by_keywords.network, by_keywords.drivers, by_keywords.num_networks)
    assert SumoSource(SumoSourceConfig(**TINY), val_networks=3).num_networks["val"] == 3
    with pytest.raises(ConfigValueError, match=r"data\.source\.networks is not an option of SumoSourceConfig"):
        SumoSource(**TINY, networks=3)
    with pytest.raises(ConfigValueError, match=r"data\.source\.dt is required"):
        SumoSource(**{k: v for k, v in TINY.items() if k != "dt"})


@pytest.mark.parametrize("profile,dt,window", [("sumo", 0.5, 23), ("sumo_av", 0.1, 51)])
def test_profiles_compose_and_instantiate(profile, dt, window):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.utils import instantiate

    from retrospect.config.schema import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name=None, overrides=[f"+data={profile}", "+seed=0", "+paths=default"])
    GlobalHydra.instance().clear()
    d = cfg.data
    spec = RolloutSpec(d.history, d.future, d.steps, d.stride)
    assert d.name == profile and d.dt == dt and spec.window == window
    assert d.source.dt == dt and spec.window * dt <= d.source.duration
    source = instantiate(d.source)
    assert isinstance(source, SumoSource) and source.splits == ("train", "val")
    assert source.drivers.num_driver_types == 60 and source.drivers.speed_factor == (0.7, 1.3)
    fp = source.fingerprint()
    json.dumps(fp)
    assert fp["sumo_version"].count(".") >= 1 and fp["dt"] == dt
    assert shutil.which("sumo") or source.tools.sumo.is_file()
