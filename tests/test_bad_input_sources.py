"""Bad input in every source's official schema: each case is a named error that names the file and the row or key,
or, with ``on_bad_input=skip``, a count by reason; never a raw library error, never silently accepted.

The corpus is generated here from the fixtures the adapter tests build (their writers for INTERACTION CSVs,
Argoverse 1 CSVs, ScenarioNet pickles, AV2 parquet files, a nuScenes table set), each damaged in one way.
"""

from __future__ import annotations

import json
import os
import pickle
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/ and tests/fixtures, whatever pytest's import mode

import test_argoverse1 as av1  # noqa: E402  (writers of the official CSV schema)
import test_interaction as ia  # noqa: E402
import test_scenarionet as sn  # noqa: E402
from retrospect.data.plausibility import LIMITS, find_implausible
from retrospect.data.rollout import DiscardCounter, RolloutSpec
from retrospect.data.scenario import AgentType, LaneMap, Recording
from retrospect.errors import (
    BadRecordError,
    BadTimeAxisError,
    DataSourceError,
    EmptyFileError,
    ImplausibleTrackError,
    MapMismatchError,
    RetrospectError,
)


# ------------------------------------------------------------------------------------------------ the corpus
@dataclass(frozen=True)
class Case:
    """One damaged input: ``write(root)`` lays it out, ``run(root, policy, discards)`` reads every rollout."""

    write: Callable[[Path], None]
    run: Callable[[Path, str, DiscardCounter], list]
    error: type[Exception]
    message: str  # regex the error must match: what is wrong and where (row / key / agent)
    counted: str  # the discard key it is counted under with on_bad_input=skip
    names: str = "file"  # what the message must contain besides: "file" = the damaged file's path


def _all(src, spec: RolloutSpec, discards: DiscardCounter) -> list:
    return [s for split in src.splits for s in src.rollouts(split, spec, discards, 0)]


# ---- INTERACTION: <root>/LOC_A/vehicle_tracks_000.csv.gz, map LOC_A.osm --------------------------------------
IA_SPEC = ia.SPEC


def _ia_run(require_map: bool = False):
    def run(root: Path, policy: str, discards: DiscardCounter) -> list:
        from retrospect.data.sources.interaction import InteractionSource

        src = InteractionSource(root=str(root), map_dir=str(root / "maps"), require_map=require_map, val_fraction=0.0,
                                on_bad_input=policy, locations=["LOC_A"])  # fmt: skip
        return _all(src, IA_SPEC, discards)

    return run


def _ia_tracks(edit: Callable[[pd.DataFrame], pd.DataFrame] | None = None, map_text: str | None = None,
               lanes_map: bool = False, shift: float = 0.0):  # fmt: skip
    def write(root: Path) -> None:
        df = ia._tracks(n_tracks=3, n_frames=120)
        df["x"] = df["x"] + shift
        ia._write(root / "LOC_A", edit(df) if edit else df)
        (root / "maps").mkdir(exist_ok=True)
        if map_text is not None:
            (root / "maps" / "LOC_A.osm").write_text(map_text)
        if lanes_map:
            ia._osm(root / "maps" / "LOC_A.osm")

    return write


def _row(df: pd.DataFrame, track: int, frame: int) -> int:
    return int(np.flatnonzero((df.track_id == track) & (df.frame_id == frame))[0])


def _ia_set(column: str, value, track: int = 2, frame: int = 30):
    def edit(df: pd.DataFrame) -> pd.DataFrame:
        df[column] = df[column].astype(object)
        df.loc[_row(df, track, frame), column] = value
        return df

    return edit


def _ia_swap_positions(df: pd.DataFrame) -> pd.DataFrame:
    """Two rows of track 1 exchange their positions (as if their timestamps had been swapped)."""
    i, j = _row(df, 1, 20), _row(df, 1, 70)
    df.loc[[i, j], ["x", "y"]] = df.loc[[j, i], ["x", "y"]].to_numpy()
    return df


INTERACTION = {
    "interaction-header-only": Case(_ia_tracks(lambda df: df.iloc[:0]), _ia_run(), EmptyFileError, "header but no rows",
                                    "bad_file:no_rows"),
    "interaction-text-in-number": Case(_ia_tracks(_ia_set("x", "abc")), _ia_run(), BadRecordError,
                                       r"line \d+ \(track_id '2'\): a missing or non-numeric value in column 'x'",
                                       "bad_track:missing_value"),
    "interaction-seconds-not-ms": Case(_ia_tracks(lambda df: df.assign(timestamp_ms=df.frame_id * 0.1)), _ia_run(),
                                       BadTimeAxisError, "not in milliseconds", "bad_file:bad_time_axis"),
    "interaction-swapped-rows": Case(_ia_tracks(_ia_swap_positions), _ia_run(), ImplausibleTrackError,
                                     r"agent '1' \(vehicle\) at step \d+ .*jumps at", "implausible:position_jump"),
    "interaction-padded-origin": Case(_ia_tracks(lambda df: _ia_set("y", 0.0, 3, 40)(_ia_set("x", 0.0, 3, 40)(df))),
                                      _ia_run(), ImplausibleTrackError, r"agent '3' \(vehicle\) at step \d+",
                                      "implausible:position_jump"),
    "interaction-map-not-lanelet2": Case(
        _ia_tracks(map_text="<ArgoverseVectorMap><node id='0' x='1' y='2' /></ArgoverseVectorMap>"),
        _ia_run(require_map=True), MapMismatchError, "LOC_A.osm: no drivable lanelet: this is not a Lanelet2 map",
        "bad_file:map_mismatch"),
    "interaction-map-of-another-location": Case(
        _ia_tracks(lanes_map=True, shift=5000.0), _ia_run(require_map=True), MapMismatchError,
        r"LOC_A.osm: 2 lanes, but only 0% of the vehicle positions", "bad_file:map_mismatch"),
}  # fmt: skip


# ---- Argoverse 1: <root>/1.csv -------------------------------------------------------------------------------
def _av1_run(root: Path, policy: str, discards: DiscardCounter) -> list:
    from retrospect.data.sources.argoverse1 import Argoverse1Source

    return _all(Argoverse1Source(root=str(root), val_fraction=0.0, on_bad_input=policy), av1.CLOSED, discards)


def _av1(edit: Callable[[pd.DataFrame], pd.DataFrame]):
    def write(root: Path) -> None:
        av1._write(root, "1.csv", edit(av1._sequence(av1._regular())))

    return write


def _agent_rows(df: pd.DataFrame) -> np.ndarray:
    return np.flatnonzero(df.OBJECT_TYPE == "AGENT")


def _av1_swap_timestamps(df: pd.DataFrame) -> pd.DataFrame:
    i, j = _agent_rows(df)[[2, 47]]  # 4.5 s apart: 36 m at 8 m/s, a jump at 360 m/s
    df.loc[[i, j], "TIMESTAMP"] = df.loc[[j, i], "TIMESTAMP"].to_numpy()
    return df


def _av1_swap_and_sort(df: pd.DataFrame) -> pd.DataFrame:
    """Swapped timestamps in a file re-sorted by time: the rows are in order, the AGENT jumps back and forth."""
    return _av1_swap_timestamps(df).sort_values("TIMESTAMP", kind="stable").reset_index(drop=True)


def _av1_set(column: str, value, row: int = 17):
    def edit(df: pd.DataFrame) -> pd.DataFrame:
        df[column] = df[column].astype(object)
        df.loc[_agent_rows(df)[row], column] = value
        return df

    return edit


AGENT = "00000000-0000-0000-0000-000000000001"
ARGOVERSE1 = {
    "argoverse1-header-only": Case(_av1(lambda df: df.iloc[:0]), _av1_run, EmptyFileError, "header but no rows",
                                   "bad_file:no_rows"),
    "argoverse1-text-in-number": Case(_av1(_av1_set("X", "abc")), _av1_run, BadRecordError,
                                      rf"line \d+ \(TRACK_ID '{AGENT}'\): missing value in column 'X' \('abc'\)",
                                      "bad_file:missing_value"),
    "argoverse1-swapped-timestamps": Case(_av1(_av1_swap_timestamps), _av1_run, BadTimeAxisError,
                                          r"line \d+ \(TRACK_ID '[\w-]+'\): TIMESTAMP .* earlier than the line before",
                                          "bad_file:time_goes_back"),
    "argoverse1-swapped-timestamps-resorted": Case(_av1(_av1_swap_and_sort), _av1_run, ImplausibleTrackError,
                                                   rf"agent '{AGENT}' \(vehicle\) at step \d+ .*jumps at",
                                                   "implausible:position_jump"),
    "argoverse1-nanoseconds": Case(_av1(lambda df: df.assign(TIMESTAMP=(df.TIMESTAMP * 1e9).round())), _av1_run,
                                   BadTimeAxisError, "not in seconds", "bad_file:time_unit"),
    "argoverse1-teleport-to-origin": Case(_av1(lambda df: _av1_set("Y", 0.0)(_av1_set("X", 0.0)(df))), _av1_run,
                                          ImplausibleTrackError, rf"agent '{AGENT}' \(vehicle\) at step \d+",
                                          "implausible:position_jump"),
}  # fmt: skip


# ---- ScenarioNet: <root>/a.pkl ---------------------------------------------------------------------------------
def _sn_run(root: Path, policy: str, discards: DiscardCounter) -> list:
    return _all(sn.source(root, on_bad_input=policy), sn.NUSCENES_SPEC, discards)


def _sn(edit: Callable[[dict], None]):
    def write(root: Path) -> None:
        data = sn.make_scenario()
        edit(data)
        sn.write_pickle(root / "a.pkl", data)

    return write


def _state(track: str, key: str, value: Callable[[np.ndarray], object]) -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        state = data["tracks"][track]["state"]
        state[key] = value(np.asarray(state[key]))

    return edit


def _as_text(arr: np.ndarray) -> np.ndarray:
    return arr.astype(str)


def _teleport(arr: np.ndarray) -> np.ndarray:
    out = arr.copy()
    out[100:, 0] += 500.0
    return out


def _meta(key: str, value) -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        if value is None:
            data["metadata"].pop(key)
        else:
            data["metadata"][key] = value

    return edit


SCENARIONET = {
    "scenarionet-valid-as-text": Case(_sn(_state("car1", "valid", lambda v: np.where(v > 0, "True", "False"))),
                                      _sn_run, BadRecordError,
                                      r"a.pkl: tracks\['car1'\].state.valid is not a boolean mask",
                                      "bad_track:mask_not_boolean"),
    "scenarionet-padding-marked-valid": Case(_sn(_state("car_late", "valid", lambda v: np.ones_like(v))), _sn_run,
                                             ImplausibleTrackError,
                                             r"agent 'car_late' \(vehicle\) at step \d+ .*jumps at",
                                             "implausible:position_jump"),
    "scenarionet-teleport": Case(_sn(_state("car1", "position", _teleport)), _sn_run, ImplausibleTrackError,
                                 r"agent 'car1' \(vehicle\) at step 20 ", "implausible:position_jump"),
    "scenarionet-position-as-text": Case(_sn(_state("car1", "position", _as_text)), _sn_run, BadRecordError,
                                         r"tracks\['car1'\].state.position is not numeric", "bad_track:not_numeric"),
    "scenarionet-length-as-text": Case(_sn(_state("car1", "length", _as_text)), _sn_run, BadRecordError,
                                       r"tracks\['car1'\].state.length is not numeric", "bad_track:not_numeric"),
    "scenarionet-velocity-as-words": Case(_sn(_state("car1", "velocity", lambda v: np.full(v.shape, "fast"))),
                                          _sn_run, BadRecordError, r"tracks\['car1'\].state.velocity is not numeric",
                                          "bad_track:not_numeric"),
    "scenarionet-ts-as-text": Case(_sn(_meta("ts", [f"{x:.1f}" for x in np.arange(sn.N_STEPS) * 0.1])), _sn_run,
                                   BadRecordError, r"a.pkl: metadata.ts is not numeric", "bad_file:not_numeric"),
    "scenarionet-sample-rate-as-text": Case(_sn(lambda d: (_meta("ts", None)(d), _meta("sample_rate", "10 Hz")(d))),
                                            _sn_run, BadRecordError, r"a.pkl: metadata.sample_rate is not numeric",
                                            "bad_file:not_numeric"),
    "scenarionet-length-key-as-text": Case(_sn(lambda d: d.__setitem__("length", "two hundred")), _sn_run,
                                           BadRecordError, r"a.pkl: length is not numeric", "bad_file:not_numeric"),
    "scenarionet-speed-limit-as-text": Case(
        _sn(lambda d: d["map_features"]["lane0"].__setitem__("speed_limit_kmh", "fast")), _sn_run, BadRecordError,
        r"map_features\['lane0'\].speed_limit_kmh is not numeric", "bad_track:lane_not_numeric"),
    "scenarionet-no-tracks": Case(_sn(lambda d: d.__setitem__("tracks", {})), _sn_run, EmptyFileError,
                                  "'tracks' is empty", "bad_file:no_rows"),
    "scenarionet-step-in-milliseconds": Case(_sn(_meta("ts", np.arange(sn.N_STEPS) * 100.0)), _sn_run, DataSourceError,
                                             "not a time step in seconds", "bad_file:bad_time_axis"),
}  # fmt: skip


# ---- Argoverse 2 (through av2): <root>/fx-0001/scenario_fx-0001.parquet -----------------------------------------
def _av2_run(root: Path, policy: str, discards: DiscardCounter) -> list:
    import test_argoverse2 as av2

    return _all(av2.forecasting(root, on_bad_input=policy), av2.SPEC, discards)


def _av2(edit: Callable[[pd.DataFrame], pd.DataFrame]):
    def write(root: Path) -> None:
        import test_argoverse2 as av2

        path = av2.write_forecasting_scenario(root / "fx-0001")
        edit(pd.read_parquet(path)).to_parquet(path)

    return write


def _av2_focal(column: str, change: Callable[[pd.Series], pd.Series]):
    def edit(frame: pd.DataFrame) -> pd.DataFrame:
        rows = (frame.track_id == "focal") & (frame.timestep >= 60)
        frame.loc[rows, column] = change(frame.loc[rows, column])
        return frame

    return edit


ARGOVERSE2 = {
    "argoverse2-no-rows": Case(_av2(lambda f: f.iloc[:0]), _av2_run, EmptyFileError, "the scenario has no rows",
                               "bad_file:no_rows"),
    "argoverse2-position-as-text": Case(_av2(lambda f: f.assign(position_x=f.position_x.astype(str))), _av2_run,
                                        BadRecordError, r"scenario_fx-0001.parquet: track \w+ position_x/y is not numeric",
                                        "bad_track:not_numeric"),
    "argoverse2-teleport": Case(_av2(_av2_focal("position_x", lambda x: x + 500.0)), _av2_run, ImplausibleTrackError,
                                r"agent 'focal' \(vehicle\) at step \d+ .*jumps at", "implausible:position_jump"),
}  # fmt: skip


# ---- nuScenes (through the devkit): a generated v1.0-mini table set ---------------------------------------------
def _nu_run(root: Path, policy: str, discards: DiscardCounter) -> list:
    from retrospect.data.sources.nuscenes import NuScenesSource

    src = NuScenesSource(dataroot=str(root / "nuscenes"), version="v1.0-mini", on_bad_input=policy,
                         challenge_splits={"train": "mini_train", "val": "mini_val"})  # fmt: skip
    return _all(src, RolloutSpec(history=4, future=12, steps=7, stride=1), discards)


def _nu(edit: Callable[[dict], None]):
    def write(root: Path) -> None:
        from fixtures.nuscenes_fixture import write_nuscenes_fixture

        fx = write_nuscenes_fixture(root / "nuscenes")
        path = fx.dataroot / "v1.0-mini" / "sample_annotation.json"
        rows = json.loads(path.read_text())
        car = fx.instances["scene-0061"]["car_a"]
        mine = [r for r in rows if r["instance_token"] == car]
        edit(mine[len(mine) // 2])
        path.write_text(json.dumps(rows))

    return write


NUSCENES = {
    "nuscenes-teleport": Case(_nu(lambda r: r["translation"].__setitem__(0, r["translation"][0] + 500.0)), _nu_run,
                              ImplausibleTrackError, r"scene \w+\): agent '\w+' \(vehicle\) at step \d+ .*jumps at",
                              "implausible:position_jump", names="sample_annotation.json"),
    "nuscenes-translation-as-text": Case(_nu(lambda r: r.__setitem__("translation", ["a", "b", "c"])), _nu_run,
                                         BadRecordError, r"sample_annotation.json: annotation \w+ .*not_numeric",
                                         "bad_track:not_numeric", names="sample_annotation.json"),
}  # fmt: skip

CORPUS = {**INTERACTION, **ARGOVERSE1, **SCENARIONET, **ARGOVERSE2, **NUSCENES}
NEEDS = {"interaction-map": "lanelet2", "argoverse2": "av2", "nuscenes": "nuscenes"}


@pytest.mark.parametrize("name", sorted(CORPUS))
def test_bad_input_is_a_named_error_or_a_counted_skip(name: str, tmp_path: Path):
    for prefix, module in NEEDS.items():
        if name.startswith(prefix):
            pytest.importorskip(module)
    case = CORPUS[name]
    root = tmp_path / "data"
    root.mkdir()
    case.write(root)
    with pytest.raises(case.error, match=case.message) as err:
        case.run(root, "error", DiscardCounter())
    assert isinstance(err.value, RetrospectError) and "\n" not in str(err.value)
    where = str(root) if case.names == "file" else case.names
    assert where in str(err.value), f"the error does not name the file: {err.value}"
    assert "on_bad_input=skip" in str(err.value), f"the error does not say what to do: {err.value}"
    discards = DiscardCounter()
    case.run(root, "skip", discards)  # no error
    assert discards[case.counted] >= 1, f"skip policy did not count {case.counted}: {dict(discards)}"


def test_the_corpus_covers_every_source():
    sources = {name.split("-")[0] for name in CORPUS}
    assert sources == {"interaction", "argoverse1", "scenarionet", "argoverse2", "nuscenes"}
    for source in sources:  # every source has a case of the one plausibility check every source goes through
        assert any(name.startswith(source) and CORPUS[name].error is ImplausibleTrackError for name in CORPUS)


# ------------------------------------------------------------------------------------------------ plausibility
def _line(speed: float, kind: AgentType, steps: int = 40, dt: float = 0.1, jump_at: int | None = None) -> Recording:
    x = np.arange(steps) * speed * dt
    if jump_at is not None:
        x[jump_at:] += 50.0
    pos = np.stack([x, np.zeros(steps)], -1)[None]
    vel = np.tile([speed, 0.0], (1, steps, 1))
    return Recording(source_id="line", dt=dt, positions=pos, headings=np.zeros((1, steps)), velocities=vel,
                     valid=np.ones((1, steps), bool), sizes=np.ones((1, 2)), types=np.array([int(kind)]),
                     agent_ids=["a"], lanes=LaneMap.empty())  # fmt: skip


def test_limits_are_per_agent_type():
    assert find_implausible(_line(30.0, AgentType.VEHICLE)) == []  # 108 km/h: a car
    (ped,) = find_implausible(_line(30.0, AgentType.PEDESTRIAN))  # ... but no pedestrian
    assert ped.reason == "implausible_speed" and ped.limit == LIMITS[AgentType.PEDESTRIAN].max_speed
    (jump,) = find_implausible(_line(10.0, AgentType.VEHICLE, jump_at=20))  # 50 m in 0.1 s
    assert (jump.reason, jump.step) == ("position_jump", 20) and jump.value == pytest.approx(510.0)
    rec = _line(10.0, AgentType.CYCLIST)
    rec.positions[0, 25, 1] = np.nan
    (nan,) = find_implausible(rec)
    assert (nan.reason, nan.step) == ("non_finite", 25)
    braking = _line(60.0, AgentType.VEHICLE, steps=60)
    braking.positions[0, 30:, 0] = braking.positions[0, 30, 0]  # from 216 km/h to standstill within one step
    (stop,) = find_implausible(braking)
    assert stop.reason == "implausible_acceleration" and stop.value > LIMITS[AgentType.VEHICLE].max_acceleration


def test_sumo_tracks_pass_the_plausibility_check():
    """The default data must not change: a small SUMO generation with the sumo profile's settings has no
    implausible track (the check would raise), so no SUMO target is ever discarded by it."""
    import test_sumo
    from retrospect.data.sources.sumo.source import SumoSource

    source = SumoSource(**test_sumo.TINY)
    for split, index in (("train", 0), ("val", 0)):
        recording = source.recording(split, index, seed=0)
        assert recording.num_agents > 5 and find_implausible(recording) == []


# ------------------------------------------------------------------------------------------------ pickles
class _Payload:
    def __init__(self, call, *args):
        self.call, self.args = call, args

    def __reduce__(self):
        return self.call, self.args


@pytest.mark.parametrize("call", ["os.system", "builtins.eval", "subprocess.call", "builtins.exec"])
def test_malicious_scenarionet_pickles_never_run(call: str, tmp_path: Path):
    import builtins
    import subprocess

    from retrospect.data.sources.scenarionet import UnsafePickleError

    marker = tmp_path / "ran"
    command = f"touch {marker}"
    payloads = {
        "os.system": _Payload(os.system, command),
        "builtins.eval": _Payload(builtins.eval, f"open({str(marker)!r}, 'w').close()"),
        "subprocess.call": _Payload(subprocess.call, ["touch", str(marker)]),
        "builtins.exec": _Payload(builtins.exec, f"open({str(marker)!r}, 'w').close()"),
    }
    data = sn.make_scenario()
    data["metadata"]["note"] = payloads[call]
    root = tmp_path / "data"
    root.mkdir()
    (root / "a.pkl").write_bytes(pickle.dumps(data))
    for policy in ("error", "skip"):  # a refused global is never skipped silently
        with pytest.raises(UnsafePickleError, match=r"a.pkl: the pickle asks for global"):
            _sn_run(root, policy, DiscardCounter())
    assert not marker.exists()


# ------------------------------------------------------------------------------------------------ config
CONF = Path(__file__).resolve().parents[1] / "conf"


@pytest.mark.parametrize("override", [
    "data.source.split_dirs={train: train/data, val: val/data}",  # as conf/data/argoverse.yaml documents it
    "+data.source.split_dirs={train: train/data, val: val/data}",
    "++data.source.split_dirs={train: train/data, val: val/data}",
])  # fmt: skip
@pytest.mark.parametrize("data", ["argoverse", "argoverse_openloop"])
def test_argoverse1_full_data_layout_can_be_set(data: str, override: str, tmp_path: Path):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.utils import instantiate

    from retrospect.config.schema import register_configs

    for split, n in (("train", 2), ("val", 1)):
        for k in range(n):
            av1._write(tmp_path / split / "data", f"{k + 1}.csv", av1._sequence(av1._regular()))
    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name="train", overrides=[f"data={data}", f"data.source.root={tmp_path}", override])
    src = instantiate(cfg.data.source)
    assert src.splits == ("train", "val")
    assert [len(src.split_files(s)) for s in src.splits] == [2, 1]
    assert len(list(src.rollouts("val", av1.CLOSED if data == "argoverse" else av1.OPEN, DiscardCounter(), 0))) == 1


def test_argoverse1_split_dirs_of_the_wrong_type_is_a_named_error(tmp_path: Path):
    from retrospect.data.sources.argoverse1 import Argoverse1Source

    with pytest.raises(DataSourceError, match=r"data.source.split_dirs=.* must map split names to folders"):
        Argoverse1Source(root=str(tmp_path), split_dirs=["train/data"])


@pytest.mark.parametrize("data", ["interaction", "argoverse", "argoverse_openloop", "argoverse2", "nuscenes",
                                  "scenarionet"])  # fmt: skip
def test_every_source_has_one_option_set(data: str):
    """One bad-input option and one coordinate bound, spelled alike in every real-data config and schema."""
    import yaml

    from retrospect.config.registry import config_modules
    from retrospect.data.sources.bad_input import BadInputPolicy
    from retrospect.data.sources.base import SourceConfig

    source = yaml.safe_load((CONF / "data" / f"{data}.yaml").read_text())["source"]
    assert source["on_bad_input"] == "error" and "max_abs_coordinate" in source
    assert not {k for k in source if k.startswith("on_bad_") and k != "on_bad_input"}
    assert not {"max_coordinate", "max_jump", "on_bad_track", "on_bad_file", "on_bad_sequence"} & set(source)
    name = {"argoverse": "argoverse1", "argoverse_openloop": "argoverse1"}.get(data, data)
    schema = config_modules("source")[name].CONFIG
    assert issubclass(schema, SourceConfig) and schema.on_bad_input is BadInputPolicy.error
