"""The bad-input policy every source applies (``data.source.on_bad_input``).

``error``: raise a named error naming file / row / key; ``skip``: drop the bad file, track or row and count it in
the discards by reason.
"""

from __future__ import annotations

import logging
from enum import Enum

from retrospect.data.rollout import DiscardCounter
from retrospect.errors import BadInputError, DataSourceError

log = logging.getLogger(__name__)


class BadInputPolicy(str, Enum):
    """What to do with bad input: raise a named error, or drop it and count it in the discards by reason."""

    error = "error"
    skip = "skip"


BAD_POLICIES: tuple[str, ...] = tuple(p.value for p in BadInputPolicy)


def bad_input_policy(value: BadInputPolicy | str) -> BadInputPolicy:
    """``data.source.on_bad_input`` as the enum (Hydra passes the enum, direct callers a string)."""
    value = getattr(value, "value", value)
    if value not in BAD_POLICIES:
        raise DataSourceError(f"data.source.on_bad_input={value!r} is not one of {BAD_POLICIES}; set it to one of them")
    return BadInputPolicy(value)


class BadPolicy:
    """Applies ``on_bad_input``: raise the error, or count it under ``<prefix>:<reason>`` and go on."""

    def __init__(self, policy: BadInputPolicy | str, discards: DiscardCounter, prefix: str) -> None:
        self.skip = bad_input_policy(policy) is BadInputPolicy.skip
        self.discards = discards
        self.prefix = prefix

    def __call__(self, error: BadInputError, reason: str | None = None) -> None:
        """Raise ``error`` or count it (``reason`` defaults to the error's own)."""
        if not self.skip:
            raise error
        self.discards[f"{self.prefix}:{reason or error.reason}"] += 1
        log.debug("skipped (%s): %s", reason or error.reason, error)
