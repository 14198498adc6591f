"""Retrospection heads. Every module of this package that declares ``CONFIG`` (its schema dataclass) is one head,
named by its module: ``config/schema.py`` stores that schema as ``schema/head/<module>`` and ``conf/head/<module>.yaml``
uses it, so a new head is one module here and one config there."""

from __future__ import annotations

import importlib
import pkgutil


def head_modules() -> dict[str, str]:
    """Head name -> module, for every module of this package that declares ``CONFIG``."""
    found = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(module, "CONFIG"):
            found[info.name] = module.__name__
    return found


def head_label(name: str) -> str:
    """The label tables and figures show for a head: its ``CONFIG.LABEL`` where it declares one, else its name."""
    module = head_modules().get(name)
    return getattr(importlib.import_module(module).CONFIG, "LABEL", name) if module else name
