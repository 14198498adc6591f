"""Components built from their config dataclass, the one place their options are declared.

A component (a data module, a scenario source) takes its config object, or, as Hydra's ``instantiate`` calls it,
the config's fields as keyword arguments: ``SumoSource(SumoSourceConfig(dt=0.5))`` and ``SumoSource(dt=0.5)`` are
the same. ``options_config`` turns either call into the config object, so a new option is one field of the config.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

from omegaconf import MISSING

from retrospect.errors import ConfigValueError

C = TypeVar("C")


def options_config(schema: type[C], config: C | None, options: Mapping[str, Any], where: str) -> C:
    """The config a component is built from: ``config`` as given (``options`` replace some of its fields), or
    ``schema(**options)``. An option the schema does not declare, and a required one not given or left MISSING,
    are a ``ConfigValueError`` naming ``<where><option>`` (``where``: e.g. ``"data.source."``)."""
    declared = [f.name for f in dataclasses.fields(schema) if f.init]
    unknown = sorted(set(options) - set(declared))
    if unknown:
        shown = ", ".join(name for name in declared if not name.startswith("_"))
        raise ConfigValueError(f"{where}{unknown[0]} is not an option of {schema.__name__}; its options are {shown}")
    if config is None:
        absent = [f.name for f in dataclasses.fields(schema) if f.init and f.name not in options
                  and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]  # fmt: skip
        if absent:
            raise ConfigValueError(f"{where}{absent[0]} is required ({schema.__name__} has no default for it); set it")
        config = schema(**options)
    elif options:
        config = dataclasses.replace(config, **options)
    unset = [f.name for f in dataclasses.fields(config) if is_missing(getattr(config, f.name))]
    if unset:
        raise ConfigValueError(f"{where}{unset[0]} is required ({schema.__name__} has no default for it); set it")
    return config


def is_missing(value: Any) -> bool:
    """Whether ``value`` is OmegaConf's MISSING (``"???"``), the default of a schema field a config must set."""
    return isinstance(value, str) and value == MISSING


def config_of(schema: type[C], node: Any) -> C:
    """The ``schema`` part of a larger config: its fields taken out of ``node`` (a dataclass, an OmegaConf node or
    a plain dict such as a checkpoint's ``data_config``); fields ``node`` lacks keep their defaults."""
    get = node.get if isinstance(node, Mapping) else lambda name, default: getattr(node, name, default)
    absent = object()
    values = {f.name: get(f.name, absent) for f in dataclasses.fields(schema) if f.init}
    return schema(**{name: value for name, value in values.items() if value is not absent})
