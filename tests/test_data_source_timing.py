"""A data config's source must record on the data's own time grid: one check (``datamodule.data_source``) for every
reader of a source (the data module, ``retrospect.stream``, ``retrospect.submit``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from retrospect.data.datamodule import RolloutDataModule, data_source
from retrospect.errors import DataSourceError

SUMO = {"_target_": "retrospect.data.sources.sumo.source.SumoSource", "dt": 0.5}
BEFORE = json.loads((Path(__file__).parent / "fixtures" / "data_configs_before_issue10.json").read_text())


def test_a_source_on_another_grid_is_named():
    with pytest.raises(DataSourceError, match=r"data\.source\.dt=0\.5 differs from data\.dt=0\.1; set data\.source\.dt: "
                                              r"\$\{\.\.dt\} in the data config"):  # fmt: skip
        data_source(SUMO, 0.1)
    for given in (SUMO, OmegaConf.create(SUMO)):  # a resolved dict (stream, submit) or the node (the data module)
        assert data_source(given, 0.5).dt == 0.5
    built = data_source(SUMO, 0.5)
    assert data_source(built, 0.5) is built  # a source object is taken as it is, and checked
    with pytest.raises(DataSourceError, match="differs from data.dt=0.1"):
        data_source(built, 0.1)


def test_the_data_module_checks_its_source(tmp_path):
    data = json.loads(json.dumps(BEFORE["sumo"]["data"]).replace("<cache>", str(tmp_path)))
    data.pop("_target_")
    assert RolloutDataModule(**data).source.dt == data["dt"]
    with pytest.raises(DataSourceError, match=f"differs from data.dt={data['dt'] * 2}"):
        RolloutDataModule(**{**data, "dt": data["dt"] * 2})
