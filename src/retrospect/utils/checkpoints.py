"""Loading the project's own checkpoints under torch's ``weights_only`` unpickler."""

from __future__ import annotations

import torch

from retrospect.data.sources.common import BadInputPolicy


def allow_config_types() -> None:
    """Allow the config enums that checkpoints written before hyperparameters were stored as plain strings may hold
    (``BadInputPolicy`` of the real-data sources); new checkpoints hold only builtins."""
    torch.serialization.add_safe_globals([BadInputPolicy])
