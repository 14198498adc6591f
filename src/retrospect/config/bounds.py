"""Ranged schema fields: the values a config option admits, declared on the field and checked after composition.

OmegaConf checks only a field's type; ``ranged(...)`` / ``required(...)`` attach ``Bounds`` that
``retrospect.config.validation`` checks on every composed config. Kept apart from ``schema`` so that the data layer
can declare its own ranged fields (``RolloutSpec``) without importing the command schemas.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING


@dataclass(frozen=True)
class Bounds:
    """The values a config option admits: numbers within ge / gt / le / lt, or one of ``choices``; ``also``: extra
    admitted values (e.g. -1 = "no limit"). None always passes where the field is Optional."""

    ge: Optional[float] = None
    gt: Optional[float] = None
    le: Optional[float] = None
    lt: Optional[float] = None
    choices: Optional[tuple] = None
    also: tuple = ()
    integer: bool = False  # for nodes without a typed schema (trainer): the value must be an int

    def admits(self, value: Any) -> bool:
        if value is None or value in self.also:
            return True
        if self.choices is not None:
            return value in self.choices
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (self.integer and not isinstance(value, int)):
            return False
        return ((self.ge is None or value >= self.ge) and (self.gt is None or value > self.gt)
                and (self.le is None or value <= self.le) and (self.lt is None or value < self.lt))  # fmt: skip

    def describe(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(map(str, self.choices))
        parts = [f"{op} {v}" for op, v in ((">=", self.ge), (">", self.gt), ("<=", self.le), ("<", self.lt)) if v is not None]
        text = ("an integer " if self.integer else "a number ") + " and ".join(parts)
        return text + "".join(f" or {v}" for v in self.also)


def ranged(default: Any = MISSING, **bounds: Any) -> Any:
    """A schema field with ``Bounds(**bounds)``, checked after composition (OmegaConf itself checks only the type)."""
    return field(default=default, metadata={"bounds": Bounds(**bounds)})


def required(**bounds: Any) -> Any:
    """A ranged field without a default: a dataclass built in code must be given it, and OmegaConf makes it MISSING
    (``???``) in a schema, so a composed config must set it."""
    return field(default=dataclasses.MISSING, metadata={"bounds": Bounds(**bounds)})
