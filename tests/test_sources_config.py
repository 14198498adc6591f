"""Every scenario source declares its options once, in its config dataclass: built from that config, or from its
fields as keywords (as Hydra instantiates ``data.source``), it is the same source."""

from __future__ import annotations

import inspect

import pytest

from conftest import shared_path
from retrospect.config.registry import config_modules
from retrospect.data.sources.argoverse1 import Argoverse1Source
from retrospect.data.sources.argoverse2 import Argoverse2Source, ForecastingSource, SensorLogSource
from retrospect.data.sources.interaction import InteractionSource
from retrospect.data.sources.nuscenes import NuScenesSource
from retrospect.data.sources.scenarionet import ScenarioNetSource, ScenarioNetSourceConfig
from retrospect.data.sources.sumo.source import SumoSource
from retrospect.errors import ConfigValueError

SOURCES = {"sumo": SumoSource, "interaction": InteractionSource, "argoverse1": Argoverse1Source,
           "argoverse2": Argoverse2Source, "nuscenes": NuScenesSource, "scenarionet": ScenarioNetSource}  # fmt: skip


def takes_its_config(cls) -> bool:
    """Whether ``cls`` is built from its config alone: ``__init__(self, config=None, /, **options)``."""
    params = list(inspect.signature(cls.__init__).parameters.values())
    return [(p.name, p.kind) for p in params] == [("self", inspect.Parameter.POSITIONAL_ONLY),
                                                  ("config", inspect.Parameter.POSITIONAL_ONLY),
                                                  ("options", inspect.Parameter.VAR_KEYWORD)]  # fmt: skip


def test_every_source_module_is_found():
    """Each module (or package) of retrospect.data.sources with a CONFIG is schema/source/<its name>; no other is."""
    assert sorted(config_modules("source")) == sorted(SOURCES)


@pytest.mark.parametrize("name", sorted(SOURCES))
def test_a_source_takes_its_config_and_declares_no_option_itself(name):
    cls = SOURCES[name]
    assert cls.Config is config_modules("source")[name].CONFIG  # the schema Hydra checks
    assert takes_its_config(cls)


def test_config_and_keywords_build_the_same_source():
    root = str(shared_path("nuscenes_mini_scenarionet"))
    options = dict(root=root, velocity="from_positions", split_lists={"val": ["scene-0103"]}, split_fractions={"train": 1.0})
    by_keywords = ScenarioNetSource(**options)
    by_config = ScenarioNetSource(ScenarioNetSourceConfig(**options))
    assert by_config.config == by_keywords.config
    assert by_config.fingerprint() == by_keywords.fingerprint()
    assert ScenarioNetSource(ScenarioNetSourceConfig(**options), hop=3).hop == 3  # keywords beside a config win
    # the schema leaves split_fractions MISSING (a dict default would merge with the YAML's); in code it defaults
    assert ScenarioNetSource(root=root).split_fractions == {"train": 0.8, "val": 0.2}


def test_an_unknown_or_missing_option_is_named():
    with pytest.raises(ConfigValueError, match=r"data\.source\.velocty is not an option of ScenarioNetSourceConfig"):
        ScenarioNetSource(root=".", velocty="given")
    with pytest.raises(ConfigValueError, match=r"data\.source\.root is required"):
        ScenarioNetSource()


def test_argoverse2_builds_the_class_of_its_format():
    forecasting = Argoverse2Source(root=str(shared_path("argoverse2_forecasting")), split_dirs={"val": "."})
    sensor = Argoverse2Source(root=str(shared_path("argoverse2_sensor_tracks")), format="sensor",
                              split_dirs={"val": "."}, targets="vehicles")  # fmt: skip
    assert type(forecasting) is ForecastingSource and type(sensor) is SensorLogSource
    assert isinstance(sensor, Argoverse2Source) and sensor.format == "sensor"
    assert len(forecasting.items("val")) >= 1 and len(sensor.items("val")) >= 1
    with pytest.raises(Exception, match=r"data\.source\.format='lidar' is not one of \('forecasting', 'sensor'\)"):
        Argoverse2Source(root=".", format="lidar")
