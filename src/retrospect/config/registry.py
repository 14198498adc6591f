"""Components found by discovery: every module of a component package that declares ``CONFIG`` (its schema
dataclass) is one component, and ``config/schema.py`` stores that schema as ``schema/<group>/<name>``. So a new
head, predictor or data source is one module in its package and one config in ``conf/<group>/``.

The name is the module's (a package counts as one module, as ``data/sources/sumo/``), or ``CONFIG.SCHEMA_NAME``
where a module keeps the file name old checkpoints import it by (``models/gru_predictor.py`` is ``schema/model/gru``).
Imports nothing of the project: a package's modules are imported when they are looked for.
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType

#: Schema group -> the package whose modules are its components.
COMPONENT_PACKAGES = {
    "source": "retrospect.data.sources",
    "model": "retrospect.models",
    "head": "retrospect.heads",
}


def config_modules(group: str) -> dict[str, ModuleType]:
    """Schema name -> module, for every module of the group's package (``COMPONENT_PACKAGES``) with a ``CONFIG``."""
    package = importlib.import_module(COMPONENT_PACKAGES[group])
    found = {}
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{package.__name__}.{info.name}")
        config = getattr(module, "CONFIG", None)
        if config is not None:
            found[getattr(config, "SCHEMA_NAME", info.name)] = module
    return found
