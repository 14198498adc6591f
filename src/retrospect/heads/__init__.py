"""Retrospection heads. Every module of this package that declares ``CONFIG`` (its schema dataclass) is one head,
named by its module: ``config/schema.py`` stores that schema as ``schema/head/<module>`` (``config/registry.py``
finds them) and ``conf/head/<module>.yaml`` uses it, so a new head is one module here and one config there."""

from __future__ import annotations

from retrospect.config.registry import config_modules


def head_label(name: str) -> str:
    """The label tables and figures show for a head: its ``CONFIG.LABEL`` where it declares one, else its name."""
    module = config_modules("head").get(name)
    return getattr(module.CONFIG, "LABEL", name) if module else name
