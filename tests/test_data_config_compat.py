"""Data configs written before the one-declaration refactor (issue 10) still build the same data.

``fixtures/data_configs_before_issue10.json`` holds, per data set, the composed ``data`` node as checkpoints store it
(``data_config``; roots as ``<shared>`` / ``<nuscenes>`` placeholders) and the scenario cache key the code of commit
9c06c71 gave it. A checkpoint's evaluation instantiates that node as it is; the same key means it reads the very
cache the training wrote (the existing caches under .cache/retrospect stay valid). For file sources the key is taken
over the fingerprint with the data root replaced by its placeholder and file modification times zeroed (they differ
between checkouts of the shared data); SUMO's is the exact key, with the SUMO version fixed. INTERACTION's
fingerprint reads its files' contents since session 11 (no root, no modification times): its three keys were
recorded anew then, from the same stored configs, and equal the key of today's ``data=interaction_cpu`` on the
shared data (its cache ``interaction-757046bbfe249097``), so a stored config still reads the cache a new training
writes.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from pathlib import Path

import pytest
from hydra.utils import instantiate
from omegaconf import OmegaConf

from retrospect.config.schema import DataConfig
from retrospect.data.datamodule import RolloutDataModule
from retrospect.data.rollout import RolloutSpec
from retrospect.data.sources.sumo.source import SumoSource
from retrospect.errors import ConfigValueError

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/fixtures, whatever pytest's import mode
from conftest import SHARED_DATA  # noqa: E402

BEFORE = json.loads((Path(__file__).parent / "fixtures" / "data_configs_before_issue10.json").read_text())
SUMO_CASES = sorted(k for k in BEFORE if k.startswith("sumo"))
FILE_CASES = {  # case -> the shared-data folder it reads
    "interaction": "interaction", "interaction_cpu": "interaction", "interaction_files": "interaction",
    "argoverse": "argoverse1_forecasting", "argoverse_openloop": "argoverse1_forecasting",
    "argoverse2": "argoverse2_forecasting", "argoverse2_sensor": "argoverse2_sensor_tracks",
    "scenarionet": "nuscenes_mini_scenarionet",
}


def stored(case: str, tmp_path: Path, **roots: str) -> dict:
    text = json.dumps(BEFORE[case]["data"]).replace("<cache>", str(tmp_path / "cache"))
    for name, path in roots.items():
        text = text.replace(f"<{name}>", path)
    return json.loads(text)


def normalised_key(dm: RolloutDataModule, roots: dict[str, str]) -> str:
    fingerprint = dm.source.fingerprint

    def portable() -> dict:
        text = json.dumps(fingerprint(), sort_keys=True, default=str)
        for name, path in roots.items():
            text = text.replace(str(Path(path).resolve()), f"<{name}>")
        return json.loads(re.sub(r'"mtime_ns": \d+', '"mtime_ns": 0', text))

    dm.source.fingerprint = portable
    return dm.cache_key()


def name_size_digest(files) -> str:
    """Argoverse 1's digest of many files without their modification times."""
    h = hashlib.sha256()
    for f in files:
        h.update(f"{f.name}:{f.stat().st_size};".encode())
    return h.hexdigest()


@pytest.fixture()
def sumo_version(monkeypatch):
    monkeypatch.setattr(SumoSource, "tools", property(lambda self: type("Tools", (), {"version": "1.28.0"})()))


@pytest.mark.parametrize("case", SUMO_CASES)
def test_sumo_cache_key_of_a_stored_config_is_unchanged(case, tmp_path, sumo_version):
    dm = instantiate(OmegaConf.create(stored(case, tmp_path)), _recursive_=False)  # as evaluation rebuilds it
    assert dm.cache_key() == BEFORE[case]["key"]


@pytest.mark.parametrize("case", sorted(FILE_CASES))
def test_file_source_cache_key_of_a_stored_config_is_unchanged(case, tmp_path, monkeypatch):
    if not (SHARED_DATA / FILE_CASES[case]).exists():
        pytest.skip(f"shared data {SHARED_DATA / FILE_CASES[case]} is absent")
    import retrospect.data.sources.argoverse1 as argoverse1

    monkeypatch.setattr(argoverse1, "files_digest", name_size_digest)
    if case.startswith("interaction"):
        pytest.importorskip("lanelet2", reason="lanelet2 (extra retrospect[interaction]) is not installed")
    roots = {"shared": str(SHARED_DATA)}
    dm = instantiate(OmegaConf.create(stored(case, tmp_path, **roots)), _recursive_=False)
    assert normalised_key(dm, roots) == BEFORE[case]["key"]


def test_nuscenes_cache_key_of_a_stored_config_is_unchanged(tmp_path):
    pytest.importorskip("nuscenes", reason="nuscenes-devkit (extra retrospect[nuscenes]) is not installed")
    from fixtures.nuscenes_fixture import write_nuscenes_fixture

    root = str(write_nuscenes_fixture(tmp_path / "nuscenes").dataroot)
    dm = instantiate(OmegaConf.create(stored("nuscenes", tmp_path, nuscenes=root)), _recursive_=False)
    assert normalised_key(dm, {"nus": root}) == BEFORE["nuscenes"]["key"]


def test_data_module_from_its_config_equals_the_keyword_form(tmp_path, sumo_version):
    data = stored("sumo", tmp_path)
    data.pop("_target_")
    by_keywords = RolloutDataModule(**data)
    by_config = RolloutDataModule(DataConfig(**data))
    assert by_config.spec == by_keywords.spec == RolloutSpec.of(data)
    assert by_config.cache_key() == by_keywords.cache_key() == BEFORE["sumo"]["key"]
    # options given beside a config replace its fields
    assert RolloutDataModule(DataConfig(**data), batch_size=3).batch_size == 3


def test_data_module_names_an_unknown_or_missing_option(tmp_path):
    data = stored("sumo", tmp_path)
    data.pop("_target_")
    with pytest.raises(ConfigValueError, match=r"data\.rollout_steps is not an option of DataConfig"):
        RolloutDataModule(**data, rollout_steps=3)
    with pytest.raises(ConfigValueError, match=r"data\.cache_dir is required"):
        RolloutDataModule(**{**data, "cache_dir": "???"})  # MISSING, as a schema leaves it
    data.pop("history")
    with pytest.raises(ConfigValueError, match=r"data\.history is required"):
        RolloutDataModule(**data)


def test_a_stored_interaction_config_reads_the_cache_of_todays_config(tmp_path):
    if not (SHARED_DATA / "interaction").exists():
        pytest.skip(f"shared data {SHARED_DATA / 'interaction'} is absent")
    pytest.importorskip("lanelet2", reason="lanelet2 (extra retrospect[interaction]) is not installed")
    from test_config import compose_train

    cfg = compose_train(["data=interaction_cpu", f"paths.shared_data={SHARED_DATA}", f"paths.cache_dir={tmp_path}"])
    today = instantiate(cfg.data, _recursive_=False)
    before = instantiate(OmegaConf.create(stored("interaction_cpu", tmp_path, shared=str(SHARED_DATA))), _recursive_=False)
    assert today.cache_key() == before.cache_key() == BEFORE["interaction_cpu"]["key"]
