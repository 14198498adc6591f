"""Frames, rollout building, masks, discards, OOD dropout, the compact store and the typed batch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from conftest import make_recording
from retrospect.data.batch import RolloutBatch, collate_rollouts, step_views
from retrospect.data.geometry import apply_transform, relative_transforms, se2_matrix, to_frame
from retrospect.data.lanes import resample_polyline, segment_lanes
from retrospect.data.rollout import DiscardCounter, RolloutSpec, build_rollout, cut_rollouts, split_sample_id
from retrospect.data.scenario import Scenario
from retrospect.data.store import RolloutStore, write_store
from retrospect.data.transforms import AgentDropout, closest_approach
from retrospect.errors import BatchValidationError, CacheError, SampleIdError, ScenarioValidationError

SPEC = RolloutSpec(history=4, future=12, steps=7, stride=1, max_lanes=40)


def samples(rec, spec=SPEC):
    d = DiscardCounter()
    return list(cut_rollouts(rec, spec, d, hop=5)), d


def test_to_frame_round_trip():
    rng = np.random.default_rng(1)
    pose = np.array([3.0, -2.0, 0.7])
    pts = rng.normal(size=(10, 2)) * 20
    local = to_frame(pts, pose)
    back = (se2_matrix(pose) @ np.c_[local, np.ones(10)].T).T[:, :2]
    np.testing.assert_allclose(back, pts, atol=1e-9)
    # the pose itself maps to the origin, and its heading to +x
    np.testing.assert_allclose(to_frame(pose[None, :2], pose), [[0, 0]], atol=1e-12)
    ahead = pose[:2] + [np.cos(pose[2]), np.sin(pose[2])]
    np.testing.assert_allclose(to_frame(ahead[None], pose), [[1, 0]], atol=1e-12)


def test_relative_transforms_compose_and_invert():
    rng = np.random.default_rng(2)
    poses = np.c_[rng.normal(size=(5, 2)) * 10, rng.uniform(-3, 3, 5)]
    t = relative_transforms(poses)
    np.testing.assert_allclose(t[np.arange(5), np.arange(5)], np.broadcast_to(np.eye(3), (5, 3, 3)), atol=1e-9)
    np.testing.assert_allclose(t[1, 3] @ t[3, 1], np.eye(3), atol=1e-9)
    np.testing.assert_allclose(t[0, 2], t[0, 4] @ t[4, 2], atol=1e-9)
    # a world point seen from frame j, moved into frame i, equals seeing it from frame i directly
    p = rng.normal(size=(4, 2)) * 10
    in_j = torch.tensor(to_frame(p, poses[3]))
    moved = apply_transform(in_j, torch.tensor(t[1, 3]))
    np.testing.assert_allclose(moved.numpy(), to_frame(p, poses[1]), atol=1e-9)


def test_segments_fixed_length_and_cover_lane():
    rec = make_recording()
    seg = segment_lanes(rec.lanes, 5, 2.0)
    assert seg.points.shape[1:] == (5, 2)
    step = np.linalg.norm(np.diff(seg.points, axis=1), axis=-1)
    assert step.max() <= 2.0 + 1e-4
    line = resample_polyline(rec.lanes.centerlines[0], 2.0)
    assert np.allclose(line[0], rec.lanes.centerlines[0][0]) and np.allclose(line[-1], rec.lanes.centerlines[0][-1])


def test_rollout_frames_and_shapes():
    out, discards = samples(make_recording())
    assert out, discards
    s = out[0]
    assert s.tracks.shape[1] == SPEC.window == 4 + 6 + 1 + 12
    # step 0's frame is the rollout frame: the target sits at the origin heading +x
    np.testing.assert_allclose(s.poses[0], [0, 0, 0], atol=1e-5)
    v = step_views(s, SPEC)
    assert v["agent_history"].shape == (7, s.num_agents, 5, 6)
    # in every step the target's current point is the origin with heading +x
    np.testing.assert_allclose(v["agent_history"][:, 0, -1, :4], np.tile([0, 0, 1, 0], (7, 1)), atol=1e-4)
    # step r's future, moved into step 0's frame, is the stored track
    t = v["transforms"]
    for r in range(7):
        fut0 = apply_transform(torch.tensor(v["target_future"][r]), torch.tensor(t[0, r])).numpy()
        c = SPEC.current_index(r)
        np.testing.assert_allclose(fut0, s.tracks[0, c + 1 : c + 13, :2], atol=1e-3)


def test_sample_ids_name_scenario_and_start_frame():
    out, _ = samples(make_recording())
    scenarios = {split_sample_id(s.source_id) for s in out}
    assert len(scenarios) == len(out)  # one id per sample
    for s in out:
        scenario, start = split_sample_id(s.source_id)
        assert s.source_id == f"{scenario}@{start}" and "@" not in scenario
    assert split_sample_id("DR_X/vehicle_tracks_000/12@40") == ("DR_X/vehicle_tracks_000/12", 40)
    for bad in ("DR_X/12", "DR_X/12@", "DR_X/12@4a"):
        with pytest.raises(SampleIdError, match="not <scenario>@<start frame>"):
            split_sample_id(bad)


def test_no_future_information_in_any_history():
    (s, *_), _ = samples(make_recording())
    base = step_views(s, SPEC)
    for r in range(SPEC.steps):
        c = SPEC.current_index(r)
        tampered = s.tracks.copy()
        tampered[:, c + 1 :] += 1000.0  # everything after step r's current time
        v = step_views(dataclasses.replace(s, tracks=tampered), SPEC)
        np.testing.assert_array_equal(v["agent_history"][r], base["agent_history"][r])
        assert not np.allclose(v["target_future"][r], base["target_future"][r])


def test_masks_follow_validity():
    rec = make_recording(gaps=True)
    out, _ = samples(rec)
    for s in out:
        v = step_views(s, SPEC)
        assert (v["agent_history"][~v["agent_history_valid"]] == 0).all()
        assert v["target_future_valid"].all() and v["agent_history_valid"][:, 0, -1].all()
        lanes_ok = v["lane_valid"]
        assert (v["lanes"][~lanes_ok] == 0).all()


def test_discards_counted_by_reason():
    rec = make_recording(num_steps=60)
    valid = rec.valid.copy()
    valid[0, 30] = False  # a hole in agent 0's track
    rec = dataclasses.replace(rec, valid=valid)
    _, d = samples(rec)
    assert d["target_not_tracked"] > 0
    short = make_recording(num_steps=SPEC.window - 1)
    out, d2 = samples(short)
    assert out == [] and d2["track_shorter_than_window"] == short.num_agents
    sc = Scenario(**{**short.__dict__, "target": 0})
    assert build_rollout(sc, SPEC) == "too_short"


def test_scenario_validation_names_the_problem():
    rec = make_recording()
    pos = rec.positions.copy()
    pos[2, 40, 0] = np.nan
    with pytest.raises(ScenarioValidationError, match="veh2.*step 40"):
        dataclasses.replace(rec, positions=pos).validate()
    with pytest.raises(ScenarioValidationError, match="target index 99"):
        Scenario(**{**rec.__dict__, "target": 99}).validate()
    with pytest.raises(ScenarioValidationError, match="headings has shape"):
        dataclasses.replace(rec, headings=rec.headings[:, :5]).validate()


def test_agent_dropout_keeps_target_and_drops_same_agents_every_step():
    (s, *_), _ = samples(make_recording(num_agents=21, gaps=False))
    drop = AgentDropout(0.1, seed=3)
    dropped = drop.dropped(s)
    assert 0 not in dropped and len(dropped) in (1, 2, 3)
    out = drop(s)
    assert out.num_agents == s.num_agents - len(dropped)
    np.testing.assert_array_equal(out.tracks[0], s.tracks[0])
    kept = np.setdiff1d(np.arange(s.num_agents), dropped)
    # the same agents are gone in every rollout step: their rows are removed from the shared tracks
    np.testing.assert_array_equal(out.tracks, s.tracks[kept])
    np.testing.assert_array_equal(drop.dropped(s), dropped)  # reproducible
    seeds_differ = {tuple(AgentDropout(0.1, seed=i).dropped(s)) for i in range(20)}
    assert len(seeds_differ) > 1  # the seed changes which agents vanish
    # expected fraction over many samples is p
    many = [AgentDropout(0.1, seed=i).dropped(s).size for i in range(400)]
    assert abs(np.mean(many) / (s.num_agents - 1) - 0.1) < 0.02


def test_store_round_trip_and_corruption(tmp_path):
    out, d = samples(make_recording())
    n = write_store(tmp_path / "train", iter(out), lambda: {"discards": dict(d)})
    store = RolloutStore(tmp_path / "train")
    assert len(store) == n == len(out)
    for a, b in zip(out, (store[i] for i in range(n))):
        for f in dataclasses.fields(a):
            np.testing.assert_array_equal(np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name)))
    (tmp_path / "train" / "tracks.npy").write_bytes(b"garbage")
    with pytest.raises(CacheError, match="tracks.npy"):
        RolloutStore(tmp_path / "train")
    manifest = tmp_path / "train" / "manifest.json"
    manifest.write_text("{")
    with pytest.raises(CacheError, match="manifest"):
        RolloutStore(tmp_path / "train")
    with pytest.raises(CacheError, match="empty"):
        write_store(tmp_path / "empty", iter([]), dict)


def test_batch_shapes_and_validate():
    out, _ = samples(make_recording())
    batch = collate_rollouts(out[:3], SPEC).validate()
    s, r, a, h, c = batch.agent_history.shape
    assert (s, r, h, c) == (3, 7, 5, 6) and a == max(x.num_agents for x in out[:3])
    assert batch.target_future.shape == (3, 7, 12, 2)
    assert batch.transforms.shape == (3, 7, 7, 3, 3)
    assert batch.lanes.shape[3:] == (5, 2)
    bad = dataclasses.replace(batch, target_future=batch.target_future[:, :, :5])
    with pytest.raises(BatchValidationError, match="target_future_valid|target_future"):
        bad.validate()
    assert isinstance(batch, RolloutBatch)


def test_nearest_agent_dropout_removes_the_agents_closest_to_the_target():
    (s, *_), _ = samples(make_recording(num_agents=21, gaps=False))
    approach = closest_approach(s)
    assert approach.shape == (s.num_agents - 1,) and np.isfinite(approach).all()
    drop = AgentDropout(0.1, seed=3, select="nearest")
    dropped = drop.dropped(s)
    assert 0 not in dropped and len(dropped) in (1, 2, 3)
    # every dropped agent comes at least as close to the target as every kept one
    kept = np.setdiff1d(np.arange(1, s.num_agents), dropped)
    assert approach[dropped - 1].max() <= approach[kept - 1].min()
    # an agent never tracked together with the target is never "nearest"
    s2 = dataclasses.replace(s, valid=s.valid.copy())
    nearest = int(np.argmin(approach)) + 1
    s2.valid[nearest] &= ~s2.valid[0]
    assert nearest not in AgentDropout(0.1, seed=3, select="nearest").dropped(s2)
    with pytest.raises(ValueError, match="select must be one of"):
        AgentDropout(0.1, select="farthest")
