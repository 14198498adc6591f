"""Derived velocities never use the future: for every source that derives them (nuScenes, Argoverse 2 sensor logs,
Argoverse 1, ScenarioNet without or ignoring ``state.velocity``) and for SUMO's reported ones, moving every position
after a rollout step's current time *in the source files* leaves that step's history (all columns: position,
heading, velocity, validity) unchanged. Recordings are built through each adapter's own fixture path (the official
schemas the adapter tests write); each fixture has an agent whose track starts at some step's current time."""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the adapter tests' fixture writers

from retrospect.data.batch import step_views
from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec, cut_rollouts
from retrospect.data.scenario import LaneMap
from retrospect.data.sources.kinematics import causal_velocity
from retrospect.errors import DataSourceError

#: Added to every source position after the cut (m): small enough for every plausibility limit and agent radius.
SHIFT = np.array([0.6, -0.4])

Samples = dict[str, RolloutSample]


def history_rows(sample: RolloutSample, spec: RolloutSpec, step: int) -> np.ndarray:
    """Step ``step``'s agent histories (features and validity), one row per agent, sorted: the agent order of a
    sample may follow later steps' distances, the set of histories may not change."""
    views = step_views(sample, spec)
    hist, valid = views["agent_history"][step], views["agent_history_valid"][step]
    rows = np.concatenate([hist.reshape(len(hist), -1), valid.reshape(len(valid), -1)], 1).astype(np.float64)
    return rows[np.lexsort(rows.T[::-1])]


def assert_history_causal(build: Callable[[float | None], Samples], spec: RolloutSpec,
                          cut_of: Callable[[RolloutSample, int], float]) -> int:  # fmt: skip
    """``build(cut)`` -> samples by id from source files whose positions after time ``cut`` are shifted (None:
    untouched); ``cut_of(sample, step)`` is that step's current time. Checks every step of every sample; returns
    how many (sample, step) pairs were checked."""
    base = build(None)
    assert base, "the fixture gave no rollouts"
    by_cut: dict[float, list[tuple[str, int]]] = defaultdict(list)
    for sid, sample in base.items():
        for r in range(spec.steps):
            by_cut[cut_of(sample, r)].append((sid, r))
    for cut, items in sorted(by_cut.items()):
        moved = build(cut)
        for sid, r in items:
            assert sid in moved, f"{sid} lost when moving positions after {cut}"
            np.testing.assert_array_equal(
                history_rows(moved[sid], spec, r), history_rows(base[sid], spec, r),
                err_msg=f"{sid} step {r}: its history changed when positions after its current time {cut} moved",
            )
            # the perturbation took effect: the step's future moved with it
            fut_moved = step_views(moved[sid], spec)["target_future"][r]
            assert not np.allclose(fut_moved, step_views(base[sid], spec)["target_future"][r])
    return sum(len(v) for v in by_cut.values())


def by_id(samples) -> Samples:
    return {s.source_id: s for s in samples}


# ---- the kinematics ---------------------------------------------------------------------------------------------


def test_causal_velocity_backward_differences_gaps_and_first_points():
    times = np.array([0.0, 0.1, 0.2, 0.35, 0.45, 2.5, 2.6])  # irregular, a 2.05 s hole before index 5
    x = np.array([0.0, 1.0, 3.0, 6.0, 7.0, 20.0, 21.0])
    pos = np.stack([x, 2 * x], -1)[None].repeat(2, 0)
    valid = np.ones((2, 7), bool)
    valid[1, [0, 3]] = False  # agent 1 starts at index 1 and misses index 3
    vel, known = causal_velocity(pos, valid, times)
    np.testing.assert_allclose(vel[0, :5, 0], [0.0, 10.0, 20.0, 20.0, 10.0])
    np.testing.assert_allclose(vel[0, :, 1], 2 * vel[0, :, 0])
    assert known[0].tolist() == [False, True, True, True, True, False, True]  # first point; after the 2.05 s hole
    np.testing.assert_allclose(vel[0, 6, 0], 10.0)
    np.testing.assert_allclose(vel[1, 4, 0], (7.0 - 3.0) / 0.25)  # across the one-step hole, over its time
    assert not vel[1, :2].any() and not vel[1, 3].any() and not known[1, :2].any()
    # an isolated point, and a hole longer than max_gap
    v2, k2 = causal_velocity(pos[:1], np.array([[False, False, True, False, False, False, False]]), times)
    assert not v2.any() and not k2.any()
    v3, _ = causal_velocity(pos[:1], valid[:1], times, max_gap=0.12)
    assert v3[0, 3, 0] == 0.0 and v3[0, 4, 0] == pytest.approx(10.0)  # 0.15 s back is too far, 0.1 s is not


def test_causal_velocity_ignores_every_later_position():
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(6, 30, 2)) * 5
    valid = rng.random((6, 30)) > 0.3
    times = np.cumsum(rng.uniform(0.05, 0.6, 30))
    vel, known = causal_velocity(pos, valid, times)
    for t in range(30):
        moved = pos.copy()
        moved[:, t + 1:] += rng.normal(size=moved[:, t + 1:].shape)
        v, k = causal_velocity(moved, valid, times)
        np.testing.assert_array_equal(v[:, : t + 1], vel[:, : t + 1])
        np.testing.assert_array_equal(k[:, : t + 1], known[:, : t + 1])


# ---- nuScenes (devkit schema) -----------------------------------------------------------------------------------


def test_nuscenes_history_ignores_later_annotations(tmp_path):
    pytest.importorskip("nuscenes", reason="nuscenes-devkit (extra retrospect[nuscenes]) is not installed")
    from fixtures.nuscenes_fixture import write_nuscenes_fixture
    from retrospect.data.sources.nuscenes import NuScenesSource

    spec = RolloutSpec(history=4, future=12, steps=7, stride=1)
    fx = write_nuscenes_fixture(tmp_path / "nuscenes")
    table = fx.dataroot / fx.version / "sample_annotation.json"
    original = json.loads(table.read_text())
    scene = "scene-0061"  # mini_train
    index = {tok: i for i, tok in enumerate(fx.samples[scene])}
    stamp = fx.timestamps[scene]

    def build(cut: float | None) -> Samples:
        rows = json.loads(json.dumps(original))
        if cut is not None:
            for ann in rows:
                i = index.get(ann["sample_token"])
                if i is not None and stamp[i] > cut:
                    ann["translation"][:2] = (np.asarray(ann["translation"][:2]) + SHIFT).tolist()
        table.write_text(json.dumps(rows))
        src = NuScenesSource(dataroot=str(fx.dataroot), version=fx.version,
                             challenge_splits={"train": "mini_train", "val": "mini_val"})  # fmt: skip
        return by_id(src.rollouts("train", spec, DiscardCounter(), seed=0))

    def cut_of(sample: RolloutSample, step: int) -> float:
        token_sample = sample.source_id.split("_", 1)[1].split("@")[0]  # the last step's current sample
        return stamp[index[token_sample] - (spec.steps - 1 - step)]

    # car_a@10's step 1 is the bicycle's first annotation (sample 5): box_velocity's forward difference there
    assert assert_history_causal(build, spec, cut_of) == 3 * spec.steps


# ---- Argoverse 2 sensor logs (feather tables through av2) --------------------------------------------------------


def test_argoverse2_sensor_history_ignores_later_sweeps(tmp_path):
    pytest.importorskip("av2", reason="av2 (extra retrospect[av2]) is not installed")
    from pyarrow import feather

    from retrospect.data.sources.argoverse2 import Argoverse2Source
    from test_argoverse2 import write_sensor_log

    spec = RolloutSpec(history=10, future=30, steps=3, stride=5)  # window 51 of the 60 sweeps
    log = tmp_path / "log-a"
    write_sensor_log(log)
    ann = feather.read_table(log / "annotations.feather").to_pandas()
    stamps = np.unique(ann["timestamp_ns"].to_numpy())
    # a car that appears beside the lead car at sweep 15, the current sweep of the first window's step 1
    late = ann[(ann["track_uuid"] == "lead") & (ann["timestamp_ns"] >= stamps[15])].copy()
    late["track_uuid"], late["ty_m"] = "late", 3.5
    ann = pd.concat([ann, late], ignore_index=True)
    poses = feather.read_table(log / "city_SE3_egovehicle.feather").to_pandas()

    def build(cut: float | None) -> Samples:
        a, p = ann.copy(), poses.copy()
        if cut is not None:  # annotations in the ego frame and the ego's own poses
            for frame in (a, p):
                after = frame["timestamp_ns"] > cut
                frame.loc[after, "tx_m"] += SHIFT[0]
                frame.loc[after, "ty_m"] += SHIFT[1]
        feather.write_feather(a, log / "annotations.feather")
        feather.write_feather(p, log / "city_SE3_egovehicle.feather")
        src = Argoverse2Source(root=str(tmp_path), format="sensor", split_dirs={"val": "."}, targets="vehicles",
                               hop=4, min_target_displacement=2.0)  # fmt: skip
        return by_id(src.rollouts("val", spec, DiscardCounter(), seed=0))

    def cut_of(sample: RolloutSample, step: int) -> float:
        return float(stamps[int(sample.source_id.rsplit("@", 1)[1]) + spec.current_index(step)])

    assert build(None)["av2_sensor/log-a/lead@0"].num_agents == 4  # lead, parked, ego and the late car
    assert assert_history_causal(build, spec, cut_of) > 3 * spec.steps


# ---- Argoverse 1 forecasting CSVs --------------------------------------------------------------------------------


def test_argoverse1_history_ignores_later_rows(tmp_path):
    from retrospect.data.sources.argoverse1 import Argoverse1Source
    from test_argoverse1 import CLOSED, _regular, _sequence, _write

    times = _regular()
    df = _sequence(times)
    # an OTHERS track that starts 8 m beside the AGENT at 1.6 s, the current time of step 1
    t0 = times[0]
    agent = df[df["OBJECT_TYPE"] == "AGENT"]
    joins = agent[agent["TIMESTAMP"] >= times[16]].assign(TRACK_ID="00000000-0000-0000-0000-000000000009",
                                                          OBJECT_TYPE="OTHERS")  # fmt: skip
    joins["Y"] += 8.0
    df = pd.concat([df, joins]).sort_values("TIMESTAMP", kind="stable").reset_index(drop=True)

    def build(cut: float | None) -> Samples:
        d = df.copy()
        if cut is not None:
            after = d["TIMESTAMP"] > cut + 1e-6
            d.loc[after, "X"] += SHIFT[0]
            d.loc[after, "Y"] += SHIFT[1]
        folder = tmp_path / ("base" if cut is None else f"cut{cut - t0:.1f}")
        _write(folder, "1.csv", d)
        src = Argoverse1Source(root=str(folder), val_fraction=0.0)
        return {s.source_id.rsplit("/", 1)[1]: s for s in src.rollouts("train", CLOSED, DiscardCounter(), 0)}

    def cut_of(sample: RolloutSample, step: int) -> float:
        return float(t0 + CLOSED.current_index(step) * 0.1)

    base = build(None)
    assert base["1@0"].num_agents == 3  # AGENT, AV and the joining track
    assert assert_history_causal(build, CLOSED, cut_of) == CLOSED.steps


# ---- ScenarioNet pickles ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("velocity", ["missing", "from_positions"])
def test_scenarionet_derived_history_ignores_later_states(tmp_path, velocity):
    """Tracks without ``state.velocity``, or with a forward-difference one (as ScenarioNet's nuScenes converter
    writes) read with ``velocity: from_positions``."""
    from retrospect.data.sources.scenarionet import ScenarioNetSource
    from test_scenarionet import make_scenario, write_pickle

    spec = RolloutSpec(history=4, future=12, steps=7, stride=1)
    k = 5  # 10 Hz pickle, 2 Hz profile
    data = make_scenario()
    data["tracks"]["car_late"]["state"]["position"][:, 0] -= 50.0  # appears at 10 s, 10 m ahead of car1
    for track in data["tracks"].values():
        state = track["state"]
        if velocity == "missing":
            del state["velocity"]
        else:
            fwd = np.zeros((len(state["valid"]), 2))
            fwd[:-1] = np.diff(state["position"][:, :2], axis=0) / 0.1
            state["velocity"] = fwd
    options = {"velocity": "from_positions"} if velocity == "from_positions" else {}

    def build(cut: float | None) -> Samples:
        d = {**data, "tracks": {tid: {**tr, "state": dict(tr["state"])} for tid, tr in data["tracks"].items()}}
        if cut is not None:
            for tr in d["tracks"].values():
                pos = tr["state"]["position"].copy()
                pos[int(cut) + 1:, :2] += SHIFT
                tr["state"]["position"] = pos
        folder = tmp_path / ("base" if cut is None else f"cut{int(cut)}")
        write_pickle(folder / "sd_synthetic_v0_0001.pkl", d)
        src = ScenarioNetSource(root=str(folder), split_fractions={"train": 1.0}, **options)
        return by_id(src.rollouts("train", spec, DiscardCounter(), seed=0))

    def cut_of(sample: RolloutSample, step: int) -> float:  # the current *source* step
        return float((int(sample.source_id.rsplit("@", 1)[1]) + spec.current_index(step)) * k)

    assert assert_history_causal(build, spec, cut_of) == 18 * spec.steps  # car1: windows at samples 0..17
    root = tmp_path / "base"
    fingerprints = {v: ScenarioNetSource(root=str(root), velocity=v).fingerprint() for v in ("given", "from_positions")}
    assert fingerprints["given"] != fingerprints["from_positions"]
    with pytest.raises(DataSourceError, match="velocity"):
        ScenarioNetSource(root=str(root), velocity="central")


# ---- SUMO: reported speed and angle ------------------------------------------------------------------------------


def test_sumo_reader_history_ignores_later_rows(tmp_path):
    """Velocity = fcd speed along the fcd angle of the same row: the reader uses no later row."""
    from retrospect.data.sources.sumo.simulate import read_fcd

    dt, n = 0.5, 30
    spec = RolloutSpec(history=4, future=6, steps=3, stride=1)
    rows = [(i * dt, "a", 10.0 + 5.0 * i, 0.0, 90.0, "car", 10.0) for i in range(n)]
    rows += [(i * dt, "b", 14.0 + 4.0 * i, 3.2, 90.0 + (i % 3), "car", 8.0 + 0.1 * i) for i in range(5, n)]
    frame = pd.DataFrame(rows, columns=["timestep_time", "vehicle_id", "vehicle_x", "vehicle_y", "vehicle_angle",
                                        "vehicle_type", "vehicle_speed"])  # fmt: skip

    def build(cut: float | None) -> Samples:
        f = frame.copy()
        if cut is not None:
            after = f["timestep_time"] > cut + 1e-9
            f.loc[after, "vehicle_x"] += SHIFT[0]
            f.loc[after, "vehicle_y"] += SHIFT[1]
        path = tmp_path / "fcd.parquet"
        f.to_parquet(path)
        rec, _, _ = read_fcd(path, dt, 0.0, n * dt, {"car": (4.0, 1.8)}, LaneMap.empty(), "t")
        return by_id(cut_rollouts(rec, spec, DiscardCounter(), hop=3, targets=[0]))

    def cut_of(sample: RolloutSample, step: int) -> float:
        return (int(sample.source_id.rsplit("@", 1)[1]) + spec.current_index(step)) * dt

    assert assert_history_causal(build, spec, cut_of) > spec.steps


def test_sumo_speed_is_that_of_the_step_ending_now():
    """SUMO's (Euler) update moves a vehicle by its new speed: the fcd speed at t is the backward difference of the
    positions over the step that ended at t, never the coming step's (checked where the heading is constant)."""
    from retrospect.data.sources.sumo.source import SumoSource
    from test_sumo import TINY

    rec = SumoSource(**{**TINY, "dt": 0.1, "duration": 20.0}).recording("train", 0, seed=0)
    p, v = rec.positions.astype(np.float64), rec.velocities.astype(np.float64)
    straight = rec.valid[:, 1:] & rec.valid[:, :-1] & (np.abs(np.diff(rec.headings, axis=1)) < 1e-6)
    changing = straight & (np.abs(np.diff(np.linalg.norm(v, axis=-1), axis=1)) > 0.05)  # accelerating or braking
    assert changing.sum() > 100
    step = (p[:, 1:] - p[:, :-1]) / rec.dt
    backward = np.linalg.norm(step - v[:, 1:], axis=-1)[changing]
    forward = np.linalg.norm(step - v[:, :-1], axis=-1)[changing]
    assert backward.max() < 1e-3 < 0.05 < np.median(forward)
