"""Evaluation on other data of a checkpoint's kind, one-step (open-loop) data end to end, evaluation without a
checkpoint, and every data override a config file documents."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from commands import succeeded
from conftest import SHARED_DATA, shared_path
from retrospect.errors import CheckpointError, DataSourceError, NoScenariosError
from retrospect.eval import data_config_for_eval, system_without_checkpoint, with_checkpoint_data
from test_cli import TINY_SUMO
from test_config import CONF, compose_train

QUIET = ["trainer.enable_progress_bar=false", "logger=none"]


def metrics(run_dir: Path) -> dict:
    return json.loads((run_dir / "metrics.json").read_text())


# ---- one rollout step (data.steps=1, the open-loop setting) --------------------------------------------------------
@pytest.fixture(scope="module")
def one_step_sumo(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("one_step")
    data = ["data.steps=1", f"paths.cache_dir={tmp / 'cache'}", "data.limit_train=32", "data.limit_val=16", *TINY_SUMO]
    succeeded("retrospect.train", "experiment=quick", "head=ret_c", "B=2", "trainer.max_epochs=1",
              f"hydra.run.dir={tmp / 'train'}", *data, *QUIET)  # fmt: skip
    return tmp, data


def test_one_step_rollouts_train_and_evaluate(one_step_sumo):
    tmp, _ = one_step_sumo
    trained = metrics(tmp / "train")
    assert trained["R"] == 1 and len(trained["minADE"]) == len(trained["MR"]) == 1
    succeeded("retrospect.eval", f"ckpt_path={trained['checkpoint']}", f"hydra.run.dir={tmp / 'eval'}", *QUIET)
    again = metrics(tmp / "eval")
    assert again["dataset"] == "sumo" and again["minADE"] == pytest.approx(trained["minADE"], abs=1e-6)


def test_a_predictor_with_nothing_to_train_is_evaluated_without_checkpoint(one_step_sumo):
    tmp, data = one_step_sumo
    succeeded("retrospect.eval", "model=constant_velocity", "K=1", f"hydra.run.dir={tmp / 'cv'}", *data, *QUIET)
    record = metrics(tmp / "cv")
    assert record["model"] == "PhysicsPredictor" and record["head"] == "none" and record["checkpoint"] is None
    assert record["K"] == 1 and len(record["minADE"]) == 1 and record["minADE"][0] > 0


def test_a_trainable_predictor_without_checkpoint_is_refused():
    with pytest.raises(CheckpointError, match="trainable parameters and ckpt_path is not set"):
        system_without_checkpoint(compose_train(["model=gru"], name="eval"))
    with pytest.raises(CheckpointError, match="model=constant_velocity"):
        system_without_checkpoint(compose_train([], name="eval"))


def test_argoverse_openloop_trains_and_evaluates_on_other_recordings(tmp_path):
    """data=argoverse_openloop (R=1) on the shared Argoverse 1 sample; then the checkpoint on 10 other sequences,
    a folder holding only a val split, given by overrides of the checkpoint's own data group."""
    csvs = sorted(shared_path("argoverse1_forecasting", "data").glob("*.csv"))
    cache = tmp_path / "cache"
    succeeded("retrospect.train", "data=argoverse_openloop", "model=gru", "head=none", "trainer.max_epochs=1",
        "data.source.limit_files=40", "data.limit_train=32", "data.limit_val=16", f"paths.cache_dir={cache}",
        f"hydra.run.dir={tmp_path / 'train'}", *QUIET)  # fmt: skip
    trained = metrics(tmp_path / "train")
    assert trained["dataset"] == "argoverse_openloop" and trained["R"] == 1
    other = tmp_path / "other"
    other.mkdir()
    for csv in csvs[-10:]:
        (other / csv.name).symlink_to(csv)
    succeeded("retrospect.eval", f"ckpt_path={trained['checkpoint']}", f"data.source.root={other}",
        "data.source.split_dirs={val: .}", f"hydra.run.dir={tmp_path / 'eval'}", *QUIET)  # fmt: skip
    record = metrics(tmp_path / "eval")
    assert record["dataset"] == "argoverse_openloop" and len(record["minADE"]) == 1
    built = {p.parent.name: sorted(c.name for c in p.parent.iterdir()) for p in cache.glob("*/val")}
    assert sorted(built.values()) == [["train", "val"], ["val"]]  # the evaluation built its split alone


# ---- the checkpoint's data config under the command line's overrides ---------------------------------------------
def fake_checkpoint(path: Path, data_name: str) -> Path:
    torch.save({"hyper_parameters": {"data_name": data_name}}, path)
    return path


def test_eval_composes_the_checkpoints_data_group(tmp_path):
    ckpt = fake_checkpoint(tmp_path / "run.ckpt", "interaction")
    args = [f"ckpt_path={ckpt}", "data.source.root=/other", "-m"]
    assert with_checkpoint_data(args) == ["data=interaction", *args]
    for unchanged in ([f"ckpt_path={ckpt}", "data=sumo"], ["data.limit_val=3"], [f"ckpt_path={tmp_path / 'absent.ckpt'}"],
                      [f"ckpt_path={ckpt},{ckpt}"]):  # fmt: skip
        assert with_checkpoint_data(unchanged) == unchanged
    assert with_checkpoint_data([f"ckpt_path={fake_checkpoint(tmp_path / 'x.ckpt', 'renamed')}"])[0] != "data=renamed"


def stored(overrides: list[str]) -> dict:
    """What a training run stores: its resolved data config."""
    return OmegaConf.to_container(compose_train(overrides).data, resolve=True)


def test_overrides_apply_on_top_of_the_stored_data_config():
    trained = stored(["data=interaction", "data.source.hop=20", "data.source.limit_files=2", "data.limit_val=9"])
    overrides = ["data=interaction", "data.source.root=${paths.shared_data}/elsewhere", "paths.cache_dir=/caches"]
    data = data_config_for_eval(compose_train(overrides, name="eval"), trained, overrides)
    assert data.source.root == str(Path(compose_train([]).paths.shared_data) / "elsewhere")
    assert data.source.hop == 20 and data.source.limit_files == 2 and data.limit_val == 9  # kept from training
    assert data.cache_dir == "/caches"
    # data=<its own data set> alone keeps every stored setting
    same = data_config_for_eval(compose_train(["data=interaction"], name="eval"), trained, ["data=interaction"])
    assert OmegaConf.to_container(same) == trained


def test_deletions_and_other_data_sets():
    trained = stored(["data=argoverse2", "data.limit_val=5"])
    overrides = ["data=argoverse2", "data.source.split_dirs.val=.", "~data.source.split_dirs.train"]
    data = data_config_for_eval(compose_train(overrides, name="eval"), trained, overrides)
    assert dict(data.source.split_dirs) == {"val": "."} and data.limit_val == 5
    other = compose_train(["data=sumo"], name="eval")
    assert data_config_for_eval(other, trained, ["data=sumo"]) is other.data


# ---- every data override a config file documents -------------------------------------------------------------------
ARGOVERSE1_FULL = ["data.source.root=/path/to/argoverse1", "data.source.split_dirs={train: train/data, val: val/data}"]
AV2_SAMPLE = ["data.source.root=${paths.shared_data}/argoverse2_forecasting", "data.source.split_dirs.val=.",
              "~data.source.split_dirs.train"]  # fmt: skip
AV2_SENSOR = ["data.source.format=sensor", "data.source.targets=vehicles", "data.source.hop=10",
              "data.source.root=${paths.shared_data}/argoverse2_sensor_tracks", "data.source.split_dirs.val=.",
              "~data.source.split_dirs.train"]  # fmt: skip
WAYMO = ["data.dt=0.1", "data.history=10", "data.future=80",
         "data.source.root=${paths.shared_data}/waymo_motion/scenarionet", "data.source.split_lists.val=[]"]  # fmt: skip
#: conf/data/<name>.yaml -> the override sets its comments document
DOCUMENTED = {
    "argoverse": [ARGOVERSE1_FULL],
    "argoverse_openloop": [ARGOVERSE1_FULL],
    "argoverse2": [AV2_SAMPLE, AV2_SENSOR],
    "interaction": [["data.source.val_list=${paths.shared_data}/interaction/recorded_trackfiles/"
                     "validation-set-list_INTERACTION-dataset_v1.txt"]],  # fmt: skip
    "nuscenes": [["data.source.dataroot=/path/to/nuscenes"],
                 ["data.source.version=v1.0-mini", "data.source.challenge_splits={train: mini_train, val: mini_val}"]],
    "scenarionet": [WAYMO, [*WAYMO, "+data.source.split_fractions.val=0.2"]],
}  # fmt: skip


def documented_overrides(text: str) -> list[str]:
    """The command-line overrides in a config file's comments (``key=value`` tokens, quoted or not, and ``~key``)."""
    found = []
    for line in text.splitlines():
        comment = line.partition("#")[2] if line.lstrip().startswith("#") else ""
        for token in shlex.split(comment.replace("(", " ").replace(")", " ")) if "data." in comment else []:
            if re.match(r"^[+~]?data\.[\w.]+(=|$)", token):
                found.append(re.sub(r"(?<=[}\]\w])\.$", "", token))  # a sentence's full stop is no part of it
    return found


def test_every_documented_override_is_listed_here():
    for path in sorted((CONF / "data").glob("*.yaml")):
        listed = {o for overrides in DOCUMENTED.get(path.stem, []) for o in overrides}
        missing = [o for o in documented_overrides(path.read_text()) if o not in listed]
        assert not missing, f"{path.name} documents overrides this test does not try: {missing}"


def datamodule(data: str, overrides: list[str], tmp_path: Path):
    from retrospect.train import build_datamodule

    cfg = compose_train([f"data={data}", *overrides, f"paths.cache_dir={tmp_path / 'cache'}"], name="data_cli")
    return build_datamodule(cfg.data)


@pytest.mark.parametrize("data", ["argoverse", "argoverse_openloop"])
def test_argoverse1_full_layout_override(data, tmp_path):
    csvs = sorted(shared_path("argoverse1_forecasting", "data").glob("*.csv"))
    for split, chosen in (("train", csvs[:6]), ("val", csvs[6:9])):
        (tmp_path / "av1" / split / "data").mkdir(parents=True)
        for csv in chosen:
            (tmp_path / "av1" / split / "data" / csv.name).symlink_to(csv)
    [overrides] = DOCUMENTED[data]
    dm = datamodule(data, [o.replace("/path/to/argoverse1", str(tmp_path / "av1")) for o in overrides], tmp_path)
    dm.setup()
    assert dm.splits() == ("train", "val") and all(len(dm.stores[s]) > 0 for s in ("train", "val"))


@pytest.mark.parametrize("which", [0, 1], ids=["forecasting_sample", "sensor_logs"])
def test_argoverse2_sample_overrides_build_only_val(which, tmp_path):
    pytest.importorskip("av2", reason="av2 (extra retrospect[av2]) is not installed")
    shared_path("argoverse2_forecasting" if which == 0 else "argoverse2_sensor_tracks")
    out = tmp_path / "run"
    proc = succeeded("retrospect.data", "data=argoverse2", *DOCUMENTED["argoverse2"][which], f"paths.cache_dir={tmp_path}",
               f"hydra.run.dir={out}")  # fmt: skip
    start = proc.stdout.index("\n{") + 1  # after the log lines of the build
    summary = json.loads(proc.stdout[start : proc.stdout.rindex("}") + 1])
    assert set(summary) == {"data", "val"} and summary["val"]["samples"] > 0


def test_interaction_official_validation_list(tmp_path):
    pytest.importorskip("lanelet2", reason="lanelet2 (extra retrospect[interaction]) is not installed")
    shared_path("interaction", "recorded_trackfiles")
    [overrides] = DOCUMENTED["interaction"]
    source = datamodule("interaction", overrides, tmp_path).source
    text = (SHARED_DATA / "interaction/recorded_trackfiles/validation-set-list_INTERACTION-dataset_v1.txt").read_text()
    listed, location = set(), None
    for line in map(str.strip, text.splitlines()):
        if line.startswith("vehicle_tracks_"):
            listed.add(f"{location}/{line.split('.')[0]}")
        location = location if line.startswith("vehicle_tracks_") else line or None
    val, train = set(source.split_recordings("val")), set(source.split_recordings("train"))
    assert val and val <= listed and not train & listed


@pytest.mark.parametrize("which", [0, 1])
def test_nuscenes_documented_overrides_name_the_absent_data(which, tmp_path):
    pytest.importorskip("nuscenes", reason="nuscenes-devkit (extra retrospect[nuscenes]) is not installed")
    cfg = compose_train(["data=nuscenes", *DOCUMENTED["nuscenes"][which]], name="data_cli")
    assert cfg.data.source.dataroot == "/path/to/nuscenes" or cfg.data.source.version == "v1.0-mini"
    with pytest.raises(Exception) as info:  # no nuScenes tables on this machine: a named error saying what to set
        datamodule("nuscenes", DOCUMENTED["nuscenes"][which], tmp_path)
    cause = info.value
    while not isinstance(cause, DataSourceError) and cause.__cause__ is not None:
        cause = cause.__cause__
    assert isinstance(cause, DataSourceError) and "data.source." in str(cause)


@pytest.mark.parametrize("which", [0, 1], ids=["waymo", "waymo_split_fraction"])
def test_scenarionet_waymo_overrides(which, tmp_path):
    """The Waymo timing on the shared conversion: its one scenario goes to train (val needs a full conversion)."""
    shared_path("waymo_motion", "scenarionet")
    dm = datamodule("scenarionet", DOCUMENTED["scenarionet"][which], tmp_path)
    assert dm.spec.window == 10 + 6 + 1 + 80 and len(dm.load_or_build("train")) > 0
    with pytest.raises(NoScenariosError, match="split 'val' holds no scenarios"):
        dm.load_or_build("val")


#: the other command lines the config files document (conf/eval.yaml, conf/model/*, conf/scheduler/plateau.yaml,
#: conf/experiment/*): each composes and passes validation; the physics ones build without a checkpoint
OTHER_DOCUMENTED = {
    "eval": [["model=constant_velocity", "K=1"], ["model=physics_oracle", "model.oracle=false", "K=4"],
             ["model=physics_oracle", "K=1"]],
    "train": [["scheduler=plateau", "callbacks=converge", "~experiment"], ["-m", "head=none,ret_s,ret_c"],
              ["experiment=sumo_retro", "head=ret_c", "system.predictor_checkpoint=/baseline/last.ckpt"],
              ["experiment=sumo_gru", "head=ret_s", "B=1"]],
}  # fmt: skip


@pytest.mark.parametrize("name, overrides", [(n, o) for n, sets in OTHER_DOCUMENTED.items() for o in sets])
def test_other_documented_command_lines(name, overrides):
    from retrospect.config.validation import validate_config

    overrides = [o.split(",")[0] for o in overrides if o != "-m"]  # one job of a sweep
    cfg = compose_train(overrides, name=name)
    validate_config(cfg)
    if name == "eval":
        assert system_without_checkpoint(cfg).num_modes == cfg.K
