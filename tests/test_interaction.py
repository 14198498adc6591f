"""INTERACTION adapter: real recordings (shared data, 2-3 files), generated files in the official schema for the
error paths, split by recording, rollouts against the spec, Lanelet2 map reading and the Hydra config."""

from __future__ import annotations

import gzip
import itertools
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from retrospect.data.batch import collate_rollouts
from retrospect.data.rollout import DiscardCounter, RolloutSpec
from retrospect.data.scenario import AgentType
from retrospect.data.sources.interaction import (
    BadTrackError,
    InteractionSource,
    MissingMapError,
    UnknownAgentTypeError,
    load_lanelet_lanes,
    parse_speed,
)
from retrospect.errors import CorruptFileError, MissingColumnError, UnknownSplitError

SHARED = Path(
    os.environ.get("RETROSPECT_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data")
)
CONF = Path(__file__).resolve().parents[1] / "conf"
SPEC = RolloutSpec(history=10, future=30, steps=7, stride=5)  # conf/data/interaction.yaml
REAL_FILES = [
    "DR_USA_Intersection_EP0/vehicle_tracks_000.csv.gz",  # has pedestrian_tracks_000 too
    "DR_USA_Roundabout_FT/vehicle_tracks_001.csv.gz",
    "DR_CHN_Roundabout_LN/vehicle_tracks_004.csv.gz",
]


@pytest.fixture(scope="module")
def interaction() -> Path:
    p = SHARED / "interaction"
    if not (p / "recorded_trackfiles").is_dir() or not (p / "maps").is_dir():
        pytest.skip(
            f"shared INTERACTION data {p} (recorded_trackfiles/, maps/) is absent; set RETROSPECT_SHARED_DATA"
        )
    return p


@pytest.fixture(scope="module")
def real_source(interaction: Path) -> InteractionSource:
    return InteractionSource(
        root=str(interaction / "recorded_trackfiles"), map_dir=str(interaction / "maps"), files=REAL_FILES,
        val_fraction=0.0,
    )  # fmt: skip


# --------------------------------------------------------------------------------------------- real data
def test_real_recordings_match_the_files_and_lanes_lie_under_traffic(
    real_source: InteractionSource, interaction: Path
):
    recs = {r.source_id: r for r in real_source.recordings("train")}
    assert len(recs) == 3
    ep0 = recs["interaction/DR_USA_Intersection_EP0/vehicle_tracks_000"]
    vehicles = ep0.types == AgentType.VEHICLE
    # Counts from the shared README: 74 vehicle tracks / 14118 rows, 23 pedestrian tracks / 3958 rows, 10 Hz.
    assert vehicles.sum() == 74 and (ep0.types == AgentType.PEDESTRIAN).sum() == 23
    assert ep0.valid[vehicles].sum() == 14118 and ep0.valid[~vehicles].sum() == 3958
    raw = pd.read_csv(interaction / "recorded_trackfiles" / REAL_FILES[0])
    peds = pd.read_csv(
        interaction / "recorded_trackfiles" / "DR_USA_Intersection_EP0" / "pedestrian_tracks_000.csv.gz"
    )
    frames = pd.concat([raw.frame_id, peds.frame_id])
    assert ep0.dt == pytest.approx(0.1) and ep0.num_steps == frames.max() - frames.min() + 1
    row = raw.iloc[1234]
    a = ep0.agent_ids.index(str(row.track_id))
    t = int(row.frame_id) - int(frames.min())
    np.testing.assert_allclose(ep0.positions[a, t], [row.x, row.y], atol=1e-3)
    np.testing.assert_allclose(ep0.velocities[a, t], [row.vx, row.vy], atol=1e-3)
    assert ep0.headings[a, t] == pytest.approx(np.arctan2(np.sin(row.psi_rad), np.cos(row.psi_rad)), abs=1e-5)
    np.testing.assert_allclose(ep0.sizes[a], [row.length, row.width], atol=1e-5)

    for rec in recs.values():
        rec.validate()
        assert len(rec.lanes) > 20
        assert rec.lanes.attributes[:, 1].max() > 0  # speed limits from the maps' speed_limit elements
        pts = rec.positions[rec.valid & (rec.types == AgentType.VEHICLE)[:, None]]
        lane_pts = np.concatenate(rec.lanes.centerlines)
        lo, hi = lane_pts.min(0) - 10.0, lane_pts.max(0) + 10.0
        inside = ((pts >= lo) & (pts <= hi)).all(1).mean()
        assert inside > 0.99, f"{rec.source_id}: only {inside:.1%} of vehicle positions inside the lane bbox"
        # Densify the centerlines to 1 m and check traffic drives on them (median distance to a lane < 2.5 m).
        dense = []
        for line in rec.lanes.centerlines:
            seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
            s = np.concatenate([[0], np.cumsum(seg)])
            q = np.linspace(0, s[-1], max(int(s[-1]), 2))
            dense.append(np.stack([np.interp(q, s, line[:, 0]), np.interp(q, s, line[:, 1])], -1))
        dense = np.concatenate(dense)
        sample = pts[:: max(len(pts) // 2000, 1)]
        d = np.sqrt(((sample[:, None] - dense[None]) ** 2).sum(-1)).min(1)
        assert np.median(d) < 2.5, (
            f"{rec.source_id}: median distance of traffic to lanes {np.median(d):.1f} m"
        )


def test_real_rollouts_follow_the_spec(real_source: InteractionSource):
    discards = DiscardCounter()
    samples = list(itertools.islice(real_source.rollouts("train", SPEC, discards, seed=0), 300))
    assert len(samples) == 300
    w = SPEC.window
    assert w == 71
    for s in samples:
        assert s.tracks.shape == (s.num_agents, w, 5) and s.valid.shape == (s.num_agents, w)
        assert s.valid[0, SPEC.history :].all()  # the target is tracked over every current and future point
        assert s.types[0] == AgentType.VEHICLE
        assert s.poses.shape == (SPEC.steps, 3) and np.allclose(s.poses[0], 0, atol=1e-4)
        assert s.step_segments.shape == (SPEC.steps, SPEC.max_lanes)
        assert len(s.segments) > 0 and np.isfinite(s.tracks).all()
    # Windows of one target start `hop` steps apart.
    starts = [
        int(s.source_id.rsplit("@", 1)[1])
        for s in samples
        if s.source_id.split("@")[0] == samples[0].source_id.split("@")[0]
    ]
    assert np.all(np.diff(starts) == real_source.hop)
    batch = collate_rollouts(samples[:4], SPEC)
    assert batch.agent_history.shape[:2] == (4, SPEC.steps)


def test_split_is_by_recording_deterministic_and_covers_locations(interaction: Path):
    kw = {"root": str(interaction / "recorded_trackfiles"), "map_dir": str(interaction / "maps")}
    a, b = InteractionSource(**kw), InteractionSource(**kw)
    train, val = a.split_recordings("train"), a.split_recordings("val")
    assert len(train) + len(val) == 63 and not set(train) & set(val)
    assert (train, val) == (b.split_recordings("train"), b.split_recordings("val"))
    locs = {n.split("/")[0] for n in train}
    assert locs == {n.split("/")[0] for n in val} and len(locs) == 7
    assert 0.15 < len(val) / 63 < 0.3
    other = InteractionSource(**kw, split_seed=1)
    assert set(other.split_recordings("val")) != set(val)
    official = InteractionSource(
        **kw,
        val_list=str(interaction / "recorded_trackfiles" / "validation-set-list_INTERACTION-dataset_v1.txt"),
    )
    oval = set(official.split_recordings("val"))
    assert {"DR_USA_Intersection_EP0/vehicle_tracks_005", "DR_USA_Roundabout_FT/vehicle_tracks_010"} <= oval
    assert len(oval) == 13 and not oval & set(official.split_recordings("train"))
    with pytest.raises(UnknownSplitError, match="test"):
        next(a.rollouts("test", SPEC, DiscardCounter(), 0))
    limited = InteractionSource(**kw, limit_files=2)
    assert len(limited.split_recordings("train")) == 2 and len(limited.split_recordings("val")) == 2
    assert json.dumps(a.fingerprint())


# --------------------------------------------------------------------------------------------- generated files
def _tracks(n_tracks: int = 3, n_frames: int = 120, seed: int = 0) -> pd.DataFrame:
    """Vehicles on straight lines at 10 Hz in the official vehicle schema (frame 1 = 100 ms)."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n_tracks):
        v, h = rng.uniform(4, 10), rng.uniform(-np.pi, np.pi)
        f = np.arange(1 + 5 * k, 1 + 5 * k + n_frames - 10 * k)
        t = (f - f[0]) * 0.1
        rows.append(pd.DataFrame({
            "track_id": k + 1, "frame_id": f, "timestamp_ms": f * 100, "agent_type": "car",
            "x": 1000 + 20 * k + v * np.cos(h) * t, "y": 950 + v * np.sin(h) * t,
            "vx": v * np.cos(h), "vy": v * np.sin(h), "psi_rad": h, "length": 4.5, "width": 1.8,
        }))  # fmt: skip
    return pd.concat(rows, ignore_index=True).round(3)


def _write(folder: Path, df: pd.DataFrame, name: str = "vehicle_tracks_000.csv.gz") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    df.to_csv(path, index=False)
    return path


def _line_of(path: Path, track: int, frame: int) -> int:
    df = pd.read_csv(path)
    return int(np.flatnonzero((df.track_id == track) & (df.frame_id == frame))[0]) + 2


def _source(root: Path, **kw) -> InteractionSource:
    return InteractionSource(
        root=str(root), map_dir=str(root / "maps"), require_map=False, val_fraction=0.0, **kw
    )


def test_generated_recording_rollouts_and_subsampling(tmp_path: Path):
    _write(tmp_path / "LOC_A", _tracks(n_tracks=3, n_frames=120))
    src = _source(tmp_path)
    d = DiscardCounter()
    samples = list(src.rollouts("train", SPEC, d, 0))
    # Track k covers 120 - 10k frames; a 71-step window every 10 steps: 5, 4 and 3 windows.
    assert len(samples) == 12 and d["map_missing"] == 1
    s = samples[0]
    # Straight constant-speed motion in the rollout frame: along +x, speed preserved.
    assert np.allclose(s.tracks[0, :, 1], 0, atol=0.05) and np.all(np.diff(s.tracks[0, :, 0]) > 0)
    assert np.allclose(np.hypot(*s.tracks[0, :, 3:5].T), np.hypot(*s.tracks[0, 0, 3:5]), atol=1e-3)
    rec = next(_source(tmp_path, dt=0.2).recordings("train"))
    assert rec.num_steps == 60 and rec.dt == 0.2
    with pytest.raises(Exception, match="whole number of frames"):
        next(_source(tmp_path, dt=0.15).recordings("train"))


def test_missing_column_names_the_column_and_file(tmp_path: Path):
    path = _write(tmp_path / "LOC_A", _tracks().drop(columns=["psi_rad"]))
    with pytest.raises(MissingColumnError, match=r"psi_rad") as e:
        next(_source(tmp_path).recordings("train"))
    assert str(path) in str(e.value)
    d = DiscardCounter()
    assert (
        list(_source(tmp_path, on_bad_input="skip").recordings("train", d)) == []
        and d["bad_file:missing_column"] == 1
    )


def test_nan_row_names_the_line_and_skip_counts_it(tmp_path: Path):
    df = _tracks()
    df["x"] = df["x"].astype(object)
    i = int(np.flatnonzero((df.track_id == 2) & (df.frame_id == 30))[0])
    df.loc[i, "x"] = ""  # an empty field, read as NaN
    path = _write(tmp_path / "LOC_A", df)
    line = _line_of(path, 2, 30)
    with pytest.raises(BadTrackError, match=rf"line {line} \(track_id '2'\).*'x'"):
        next(_source(tmp_path).recordings("train"))
    d = DiscardCounter()
    rec = next(_source(tmp_path, on_bad_input="skip").recordings("train", d))
    assert d["bad_track:missing_value"] == 1 and rec.agent_ids == ["1", "3"]


@pytest.mark.parametrize(
    "column, value, error, reason",
    [
        ("agent_type", "tram", UnknownAgentTypeError, "unknown_agent_type"),
        ("y", 5.0e7, BadTrackError, "absurd_coordinate"),
        ("width", 0.0, BadTrackError, "invalid_size"),
        ("timestamp_ms", 123, BadTrackError, "timestamp_mismatch"),
    ],
)
def test_bad_rows_raise_named_errors_or_are_counted(tmp_path: Path, column, value, error, reason):
    df = _tracks()
    i = int(np.flatnonzero((df.track_id == 3) & (df.frame_id == 40))[0])
    df[column] = df[column].astype(object)
    df.loc[i, column] = value
    path = _write(tmp_path / "LOC_A", df)
    with pytest.raises(error, match=rf"{path.name}: line {_line_of(path, 3, 40)} \(track_id '3'\)"):
        next(_source(tmp_path).recordings("train"))
    d = DiscardCounter()
    rec = next(_source(tmp_path, on_bad_input="skip").recordings("train", d))
    assert d[f"bad_track:{reason}"] == 1 and rec.agent_ids == ["1", "2"]


def test_truncated_gzip_is_a_named_error_or_a_counted_skip(tmp_path: Path):
    path = _write(tmp_path / "LOC_A", _tracks(n_frames=400))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CorruptFileError, match="truncated or corrupt") as e:
        next(_source(tmp_path).recordings("train"))
    assert str(path) in str(e.value)
    d = DiscardCounter()
    assert (
        list(_source(tmp_path, on_bad_input="skip").rollouts("train", SPEC, d, 0)) == []
        and d["bad_file:corrupt"] == 1
    )
    (tmp_path / "LOC_A" / path.name).write_bytes(gzip.compress(b"track_id,frame_id\n1,2,3,4\n5,6\n" * 3))
    with pytest.raises((CorruptFileError, MissingColumnError)):
        next(_source(tmp_path).recordings("train"))


def test_missing_map_names_the_expected_path(tmp_path: Path):
    _write(tmp_path / "LOC_A", _tracks())
    with pytest.raises(MissingMapError, match=str(tmp_path / "maps" / "LOC_A.osm")):
        next(
            InteractionSource(root=str(tmp_path), map_dir=str(tmp_path / "maps"), val_fraction=0).recordings(
                "train"
            )
        )


def test_pedestrians_join_as_context_with_velocity_heading(tmp_path: Path):
    veh = _tracks(n_tracks=1)
    _write(tmp_path / "LOC_A", veh)
    f = np.arange(10, 60)
    ped = pd.DataFrame({
        "track_id": "P1", "frame_id": f, "timestamp_ms": f * 100, "agent_type": "pedestrian/bicycle",
        "x": 1005 + 0.0 * f, "y": 950 + 0.12 * (f - 10), "vx": 0.0, "vy": 1.2,
    })  # fmt: skip
    _write(tmp_path / "LOC_A", ped, "pedestrian_tracks_000.csv")
    rec = next(_source(tmp_path).recordings("train"))
    p = rec.agent_ids.index("P1")
    assert rec.types[p] == AgentType.PEDESTRIAN and rec.valid[p].sum() == 50
    assert np.allclose(rec.headings[p][rec.valid[p]], np.pi / 2)
    assert next(_source(tmp_path, include_pedestrians=False).recordings("train")).num_agents == 1


def test_split_fraction_per_location_and_fingerprint(tmp_path: Path):
    for loc in ("LOC_A", "LOC_B"):
        for k in range(4):
            _write(tmp_path / loc, _tracks(n_frames=80, seed=k), f"vehicle_tracks_00{k}.csv.gz")
    kw = {"root": str(tmp_path), "map_dir": str(tmp_path / "maps"), "require_map": False}
    src = InteractionSource(**kw, val_fraction=0.25)
    val = src.split_recordings("val")
    assert sorted(n.split("/")[0] for n in val) == ["LOC_A", "LOC_B"]  # one recording of each location
    assert not set(val) & set(src.split_recordings("train"))
    fp = json.dumps(src.fingerprint())
    # a copy of the data elsewhere, with new modification times, keys the same cache
    copied = tmp_path.parent / f"{tmp_path.name}_copy"
    shutil.copytree(tmp_path, copied)
    for f in copied.rglob("*.csv.gz"):
        os.utime(f, (0, 0))
    copy = {**kw, "root": str(copied), "map_dir": str(copied / "maps")}
    assert json.dumps(InteractionSource(**copy, val_fraction=0.25).fingerprint()) == fp
    _write(tmp_path / "LOC_A", _tracks(n_frames=90), "vehicle_tracks_000.csv.gz")
    assert json.dumps(InteractionSource(**kw, val_fraction=0.25).fingerprint()) != fp
    only = InteractionSource(**kw, files=["LOC_B/vehicle_tracks_00[12]*"], val_fraction=0.0)
    assert only.split_recordings("train") == ["LOC_B/vehicle_tracks_001", "LOC_B/vehicle_tracks_002"]
    with pytest.raises(Exception, match="matches no vehicle track file"):
        InteractionSource(**kw, files=["LOC_C/*"])


# --------------------------------------------------------------------------------------------- Lanelet2 maps
def _osm(path: Path) -> None:
    """A two-lanelet Lanelet2 map in lat/lon (x ~ lon * 111 km, y ~ lat * 110.6 km near the origin)."""

    def ll(x: float, y: float) -> str:
        return f'lat="{y / 110574.0:.11f}" lon="{x / 111320.0:.11f}"'

    nodes = {
        1: (1000, 1003),
        2: (1050, 1003),
        3: (1000, 997),
        4: (1050, 997),
        5: (1100, 1003),
        6: (1100, 997),
    }
    body = "".join(f'  <node id="{i}" visible="true" version="1" {ll(*xy)} />\n' for i, xy in nodes.items())
    for wid, (a, b) in {10: (1, 2), 11: (3, 4), 12: (2, 5), 13: (4, 6)}.items():
        body += (f'  <way id="{wid}" visible="true" version="1"><nd ref="{a}" /><nd ref="{b}" />'
                 '<tag k="type" v="line_thin" /><tag k="subtype" v="solid" /></way>\n')  # fmt: skip
    body += ('  <relation id="50" visible="true" version="1"><tag k="sign_type" v="36kmh" />'
             '<tag k="subtype" v="speed_limit" /><tag k="type" v="regulatory_element" /></relation>\n')  # fmt: skip
    for rid, (left, right, extra) in {
        20: (10, 11, ""),
        21: (12, 13, '<tag k="turn_direction" v="left" />'),
    }.items():
        body += (f'  <relation id="{rid}" visible="true" version="1"><member type="way" ref="{left}" role="left" />'
                 f'<member type="way" ref="{right}" role="right" /><member type="relation" ref="50" '
                 'role="regulatory_element" /><tag k="location" v="urban" /><tag k="one_way" v="yes" />'
                 f'<tag k="subtype" v="road" /><tag k="type" v="lanelet" />{extra}</relation>\n')  # fmt: skip
    path.write_text(f'<?xml version="1.0"?>\n<osm version="0.6" generator="test">\n{body}</osm>\n')


def test_lanelet_map_reader_on_a_generated_map(tmp_path: Path):
    pytest.importorskip("lanelet2")
    _osm(tmp_path / "LOC_A.osm")
    lanes = load_lanelet_lanes(tmp_path / "LOC_A.osm")
    assert lanes.ids == ["20", "21"]
    first = lanes.centerlines[0]
    # The devkit's projection gives local metres; UTM's scale 3 deg off its central meridian is ~1.001.
    np.testing.assert_allclose(first[0], [1000, 1000], rtol=2e-3)
    np.testing.assert_allclose(first[-1], [1050, 1000], rtol=2e-3)
    np.testing.assert_allclose(lanes.attributes[:, 1], 10.0, atol=1e-5)  # 36 km/h
    assert lanes.attributes[:, 2].tolist() == [0.0, 1.0] and lanes.attributes[:, 0].tolist() == [0.0, 0.0]
    assert (
        parse_speed("15mph") == pytest.approx(6.7056)
        and parse_speed("fast") == 0.0
        and parse_speed(None) == 0.0
    )
    veh = _tracks(n_tracks=2, n_frames=100)  # driven along the two lanes (this map is the location's own)
    start = veh.groupby("track_id").frame_id.transform("min")
    veh = veh.assign(x=1000.0 + (veh.frame_id - start) * 1.0, y=1000.0, vx=10.0, vy=0.0, psi_rad=0.0)
    _write(tmp_path / "LOC_A", veh)
    src = InteractionSource(root=str(tmp_path), map_dir=str(tmp_path), val_fraction=0.0, files=["LOC_A/*"])
    rec = next(src.recordings("train"))
    assert len(rec.lanes) == 2


# --------------------------------------------------------------------------------------------- Hydra config
def test_hydra_config_composes_and_instantiates(interaction: Path):
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from retrospect.config.schema import register_configs

    register_configs()  # stores every source schema, this one included
    over = [
        "+data=interaction",
        "+paths=default",
        "+seed=0",
        f"paths.shared_data={SHARED}",
        "paths.cache_dir=/tmp/c",
    ]
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name=None, overrides=over + [f"data.source.files=[{REAL_FILES[1]}]"])
        assert (cfg.data.dt, cfg.data.history, cfg.data.future, cfg.data.steps, cfg.data.stride) == (
            0.1,
            10,
            30,
            7,
            5,
        )
        src = instantiate(cfg.data.source)
        assert src.dt == 0.1 and src.split_recordings("train") == ["DR_USA_Roundabout_FT/vehicle_tracks_001"]
        with pytest.raises(Exception, match="on_bad_input"):
            compose(config_name=None, overrides=over + ["data.source.on_bad_input=skp"])
