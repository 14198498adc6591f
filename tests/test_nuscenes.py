"""nuScenes adapter on a generated data set in the devkit's own schema, loaded through the real devkit classes."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("nuscenes", reason="nuscenes-devkit (extra retrospect[nuscenes]) is not installed")
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/fixtures, whatever pytest's import mode

from fixtures.nuscenes_fixture import (
    DISCARDED_TOKENS,
    SCENES,
    VALID_TOKENS,
    lane_tokens,
    write_nuscenes_fixture,
)
from retrospect.data.rollout import DiscardCounter, RolloutSpec
from retrospect.data.scenario import AgentType
from retrospect.data.sources.nuscenes import (
    NuScenesFileMissingError,
    NuScenesSource,
    quaternion_yaw,
)
from retrospect.errors import BadFileError, BadRecordError, DataSourceError, MissingExtraError, SplitError

SPEC = RolloutSpec(history=4, future=12, steps=7, stride=1)
MINI = {"train": "mini_train", "val": "mini_val"}


@pytest.fixture(scope="module")
def fixture_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("nuscenes")
    return write_nuscenes_fixture(root)


@pytest.fixture()
def fresh_root(tmp_path):
    """A private copy for tests that damage files."""
    return write_nuscenes_fixture(tmp_path / "nuscenes")


def make(fx, **kwargs) -> NuScenesSource:
    kwargs.setdefault("version", fx.version)
    kwargs.setdefault("challenge_splits", MINI)
    return NuScenesSource(dataroot=str(fx.dataroot), **kwargs)


def run(src: NuScenesSource, split: str):
    d = DiscardCounter()
    return list(src.rollouts(split, SPEC, d, seed=0)), d


def expected_discards(scenes: int = 1) -> dict:
    return {reason: scenes * len(tokens) for reason, tokens in DISCARDED_TOKENS.items()}


def test_counts_per_split_and_reason(fixture_root):
    src = make(fixture_root)
    assert src.splits == ("train", "val")
    for split, scene in (("train", "scene-0061"), ("val", "scene-0103")):
        samples, d = run(src, split)
        assert len(samples) == len(VALID_TOKENS)
        assert dict(d) == expected_discards()
        want = [f"nuscenes/{fixture_root.challenge_token(scene, a, i)}@0" for a, i in VALID_TOKENS]
        assert [s.source_id for s in samples] == want
        assert src.stats["static_object_annotations"] == 30  # the cone in each of the scene's 30 samples


def test_rollout_content_matches_annotations(fixture_root):
    src = make(fixture_root)
    samples, _ = run(src, "train")
    s = samples[0]  # car_a@10: rollout steps at samples 4..10, window samples 0..22
    _, x0, y0 = SCENES["scene-0061"]
    assert s.tracks.shape[1] == SPEC.window == 23
    assert s.valid[0].all()
    # origin = car_a's pose at the first step's current time (sample 4)
    np.testing.assert_allclose(s.origin, [x0 + 20.0, y0, 0.0], atol=1e-9)
    np.testing.assert_allclose(s.poses[:, 0], 5.0 * np.arange(7), atol=1e-4)
    np.testing.assert_allclose(s.poses[:, 1:], 0.0, atol=1e-5)
    np.testing.assert_allclose(s.tracks[0, :, 0], 5.0 * np.arange(-4, 19), atol=1e-4)
    # backward differences: 5 m per sample over ~0.5 s (timestamps have ms jitter); 0 at the first annotation
    np.testing.assert_allclose(s.tracks[0, 1:-1, 3], 10.0, rtol=0.05)
    np.testing.assert_allclose(s.sizes[0], [4.6, 1.9])
    assert s.types[0] == AgentType.VEHICLE
    # agents: truck (VEHICLE), pedestrian, bicycle (CYCLIST); no cone; car_c appears after the window
    assert sorted(s.types[1:].tolist()) == [AgentType.VEHICLE, AgentType.PEDESTRIAN, AgentType.CYCLIST]
    truck = int(np.flatnonzero(s.types == AgentType.VEHICLE)[1])
    assert not s.valid[truck, 12] and s.valid[truck, 11] and s.valid[truck, 13]  # the gap at sample 12
    bike = int(np.flatnonzero(s.types == AgentType.CYCLIST)[0])
    assert not s.valid[bike, :5].any() and s.valid[bike, 5:].all()


def test_padded_history_before_scene_start(fixture_root):
    samples, _ = run(make(fixture_root), "train")
    s = samples[1]  # car_a@8: window starts at sample -2
    assert not s.valid[0, :2].any() and s.valid[0, 2:].all()
    np.testing.assert_allclose(s.tracks[0, :2], 0.0)


def test_token_step_first(fixture_root):
    samples, d = run(make(fixture_root, token_step="first"), "train")
    # anchored at the first step a rollout needs 6 + 12 samples after the token and none before it:
    # car_a@3 becomes valid; ped@15, truck_b@14 (and car_a@20, car_c@25) run past the scene's 30 samples
    assert len(samples) == 3
    assert dict(d) == {"token_too_close_to_scene_end": 4, "target_not_tracked_for_rollout": 1}
    _, x0, _ = SCENES["scene-0061"]
    np.testing.assert_allclose([s.origin[0] for s in samples], [x0 + 50.0, x0 + 40.0, x0 + 15.0])  # the token


def test_lanes_from_map_expansion(fixture_root):
    src = make(fixture_root)
    samples, _ = run(src, "train")
    s = samples[0]
    assert len(s.segments) > 0
    # lane_main runs along the target's path: its segments sit at y = 0 in the rollout frame
    on_main = np.abs(s.segments[..., 1]).max(1) < 1e-3
    assert on_main.any()
    # and lane_adjacent at y = 3.5
    assert (np.abs(s.segments[..., 1] - 3.5).max(1) < 1e-3).any()
    # nothing from lane_far (2 km away)
    assert np.abs(s.segments).max() < SPEC.lane_radius + 50
    lanes, _ = src._location_lanes("singapore-onenorth")
    tokens = lane_tokens("singapore-onenorth")
    attrs = dict(zip(lanes.ids, lanes.attributes.tolist()))
    assert attrs[tokens["connector_left"]] == [1.0, 0.0, 1.0]  # lane connector: intersection, left turn
    assert attrs[tokens["lane_main"]] == [0.0, 0.0, 0.0]


def test_lanes_agree_with_devkit_get_lanes_in_radius(fixture_root):
    from retrospect.data.sources.nuscenes import import_devkit

    import_devkit()  # applies the matplotlib style workaround before static_layers imports map_api
    from nuscenes.map_expansion.map_api import NuScenesMap
    from nuscenes.prediction.input_representation.static_layers import get_lanes_in_radius

    src = make(fixture_root)
    src._load()
    _, index = src._location_lanes("singapore-onenorth")
    nmap = NuScenesMap(dataroot=str(fixture_root.dataroot), map_name="singapore-onenorth")
    _, x0, y0 = SCENES["scene-0061"]
    for x, y, r in ((x0 + 20, y0, 50.0), (x0 + 240, y0 + 5, 30.0), (x0 + 2050, y0 + 2000, 10.0)):
        ours = set(index.near(np.array([[x, y]]), r).ids)
        devkit = set(get_lanes_in_radius(x, y, r, 1.0, nmap))
        # the devkit tests polygons in a square patch; ours tests centerline points in a disc: same lanes here
        assert ours == devkit, (x, y, r)


def test_quaternion_yaw_matches_devkit():
    from nuscenes.eval.common.utils import quaternion_yaw as devkit_yaw
    from pyquaternion import Quaternion

    rng = np.random.default_rng(0)
    for yaw in rng.uniform(-math.pi, math.pi, 20):
        q = Quaternion(axis=[0, 0, 1], angle=yaw) * Quaternion(axis=[1, 0, 0], angle=0.01)
        assert abs(quaternion_yaw(np.array(q.elements)) - devkit_yaw(q)) < 1e-9


@pytest.mark.parametrize(
    "relpath, what",
    [
        ("v1.0-mini/sample.json", "table sample.json"),
        ("v1.0-mini/sample_annotation.json", "table sample_annotation.json"),
        ("maps/prediction/prediction_scenes.json", "prediction split file"),
        ("maps/expansion/boston-seaport.json", "map expansion for location 'boston-seaport'"),
    ],
)
def test_missing_files_are_named_before_the_devkit_runs(fresh_root, relpath, what):
    (fresh_root.dataroot / relpath).unlink()
    with pytest.raises(NuScenesFileMissingError) as err:
        make(fresh_root)
    assert what in str(err.value) and str(fresh_root.dataroot / relpath) in str(err.value)


def test_missing_semantic_prior_and_dataroot(fresh_root, tmp_path):
    maps = json.loads((fresh_root.dataroot / "v1.0-mini" / "map.json").read_text())
    (fresh_root.dataroot / maps[0]["filename"]).unlink()
    with pytest.raises(NuScenesFileMissingError, match="semantic prior"):
        make(fresh_root)
    with pytest.raises(NuScenesFileMissingError, match="dataroot folder"):
        NuScenesSource(dataroot=str(tmp_path / "nowhere"), version="v1.0-mini", challenge_splits=MINI)


def test_map_free_runs(fresh_root):
    (fresh_root.dataroot / "maps" / "expansion" / "boston-seaport.json").unlink()
    src = make(fresh_root, on_missing_map="map_free")
    val, d = run(src, "val")  # scene-0103 is in boston-seaport
    assert len(val) == len(VALID_TOKENS) and dict(d) == expected_discards()
    assert all(len(s.segments) == 0 for s in val)
    assert src.stats["map_free:boston-seaport"] == len(VALID_TOKENS)
    train, _ = run(src, "train")  # singapore-onenorth still has its map
    assert all(len(s.segments) > 0 for s in train)
    no_map, _ = run(make(fresh_root, map=False), "train")
    assert all(len(s.segments) == 0 for s in no_map)


def _edit_annotations(root: Path, agent_token: str, edit) -> str:
    path = root / "v1.0-mini" / "sample_annotation.json"
    rows = json.loads(path.read_text())
    hit = next(r for r in rows if r["instance_token"] == agent_token)
    edit(hit)
    path.write_text(json.dumps(rows))
    return hit["token"]


def test_bad_annotation_error_or_skip(fresh_root):
    truck = fresh_root.instances["scene-0061"]["truck_b"]
    ann = _edit_annotations(fresh_root.dataroot, truck, lambda r: r["translation"].__setitem__(0, float("nan")))
    with pytest.raises(BadRecordError) as err:
        run(make(fresh_root), "train")
    assert "sample_annotation.json" in str(err.value) and ann in str(err.value) and "non_finite" in str(err.value)
    samples, d = run(make(fresh_root, on_bad_input="skip"), "train")
    assert len(samples) == len(VALID_TOKENS)
    assert d["bad_track:non_finite"] == 1
    assert d["target_bad_track"] == 2  # both truck_b tokens now name a dropped instance
    assert d["target_not_tracked_for_rollout"] == 0
    assert all(AgentType.VEHICLE not in s.types[1:] for s in samples[:2])  # the truck is gone from car_a's scene


def test_absurd_coordinate_and_bad_rotation(fresh_root):
    ped = fresh_root.instances["scene-0061"]["ped"]
    _edit_annotations(fresh_root.dataroot, ped, lambda r: r.__setitem__("translation", [3e6, 0.0, 0.0]))
    with pytest.raises(BadRecordError, match="absurd_coordinate"):
        run(make(fresh_root), "train")
    bike = fresh_root.instances["scene-0061"]["bike"]
    _edit_annotations(fresh_root.dataroot, bike, lambda r: r.__setitem__("rotation", [2.0, 0.0, 0.0, 0.0]))
    _, d = run(make(fresh_root, on_bad_input="skip"), "train")
    assert d["bad_track:absurd_coordinate"] == 1 and d["bad_track:bad_rotation"] == 1
    assert d["target_bad_track"] == 1  # the ped@15 token


def test_missing_annotation_key(fresh_root):
    car = fresh_root.instances["scene-0061"]["car_a"]
    ann = _edit_annotations(fresh_root.dataroot, car, lambda r: r.pop("translation"))
    with pytest.raises(BadRecordError, match=f"{ann}.*missing_key 'translation'"):
        run(make(fresh_root), "train")
    samples, d = run(make(fresh_root, on_bad_input="skip"), "train")
    assert d["bad_track:missing_key"] == 1 and d["target_bad_track"] == 4  # car_a's four tokens
    assert len(samples) == 1  # ped@15


def test_truncated_table(fresh_root):
    path = fresh_root.dataroot / "v1.0-mini" / "sample_annotation.json"
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(BadFileError, match="could not load the tables.*truncated"):
        run(make(fresh_root), "train")


def test_unknown_category(fresh_root):
    path = fresh_root.dataroot / "v1.0-mini" / "category.json"
    cats = json.loads(path.read_text())
    for c in cats:
        if c["name"] == "human.pedestrian.adult":
            c["name"] = "spaceship.alien"
    path.write_text(json.dumps(cats))
    with pytest.raises(BadRecordError, match="'spaceship.alien', not a nuScenes category"):
        run(make(fresh_root), "train")
    samples, d = run(make(fresh_root, on_bad_input="skip"), "train")
    assert d["bad_track:unknown_category"] == 1 and len(samples) == len(VALID_TOKENS) - 1


def test_config_errors(fixture_root):
    with pytest.raises(DataSourceError, match="2 Hz keyframes"):
        make(fixture_root, dt=0.1)
    with pytest.raises(SplitError, match="does not belong to version"):
        make(fixture_root, challenge_splits={"train": "train"})
    with pytest.raises(SplitError, match="not a prediction challenge split"):
        make(fixture_root, challenge_splits={"train": "mini_test"})
    with pytest.raises(SplitError, match="unknown split"):
        make(fixture_root).tokens("test")
    with pytest.raises(DataSourceError, match="token_step"):
        make(fixture_root, token_step="middle")


def test_missing_devkit_is_a_named_error(fixture_root, monkeypatch):
    for name in ("nuscenes.nuscenes", "nuscenes.prediction", "nuscenes.map_expansion.map_api",
                 "nuscenes.eval.prediction.splits"):
        monkeypatch.setitem(sys.modules, name, None)  # makes ``import`` raise ImportError
    with pytest.raises(MissingExtraError, match=r"pip install retrospect\[nuscenes\]"):
        run(make(fixture_root), "train")


def test_fingerprint(fixture_root):
    fp = make(fixture_root).fingerprint()
    json.dumps(fp)
    assert fp["version"] == "v1.0-mini" and any(f["path"].endswith("sample_annotation.json") for f in fp["files"])
    assert make(fixture_root, token_step="first").fingerprint() != fp


def test_yaml_composes_against_schema(fixture_root, monkeypatch):
    from hydra import compose, initialize_config_dir
    from hydra.core.config_store import ConfigStore
    from hydra.utils import instantiate

    import retrospect.data.sources.nuscenes as module
    from retrospect.config.schema import register_configs

    monkeypatch.setenv("NUSCENES_ROOT", str(fixture_root.dataroot))
    register_configs()
    ConfigStore.instance().store(group="schema/source", name="nuscenes", node=module.CONFIG)
    conf = Path(__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose(overrides=["+data=nuscenes", "+paths=default", "+seed=0", "data.source.version=v1.0-mini",
                                 "data.source.challenge_splits={train: mini_train, val: mini_val}"])
        assert (cfg.data.history, cfg.data.future, cfg.data.steps, cfg.data.stride) == (4, 12, 7, 1)
        src = instantiate(cfg.data.source)
        assert src.splits == ("train", "val") and src.dataroot == fixture_root.dataroot.resolve()
