"""The latent memory of live targets (``models/memory.py``): the states a target's own earlier steps left behind.

At frame ``now`` the entry a target left ``j`` steps earlier (``j * stride`` frames) fills slot j-1, with the transform
from that step's frame into now's, exactly the rollout memory of the offline step; an entry of a step the target
missed (not measured at its frame) is absent, as the offline rollout has none to miss. Entries are the predictor's own
states, computed from frames that had arrived by their step, so nothing later than ``now`` can enter.
"""

from __future__ import annotations

import numpy as np
import torch

from retrospect.models.memory import MemoryView
from retrospect.streaming.buffer_view import relative_transforms
from retrospect.streaming.state import TargetState


def live_memory_view(targets: list[TargetState], poses: np.ndarray, now: int, size: int, stride: int,
                     entry_dim: int) -> MemoryView:  # fmt: skip
    """The memory of targets (N) at frame ``now``, ``poses`` (N, 3) world: slot j-1 holds the entry of j steps ago."""
    n = len(targets)
    entries = torch.zeros(n, size, entry_dim)
    transforms = torch.eye(3).repeat(n, size, 1, 1)
    present = torch.zeros(n, size, dtype=torch.bool)
    rows, slots, past_poses, kept = [], [], [], []
    for i, target in enumerate(targets):
        for past in target.memory:
            age, rest = divmod(now - past.index, stride)
            if rest == 0 and 1 <= age <= size:
                rows.append(i), slots.append(age - 1), past_poses.append(past.pose), kept.append(past.entry)
    if rows:
        rows_t, slots_t = torch.tensor(rows), torch.tensor(slots)
        entries[rows_t, slots_t] = torch.stack(kept)
        moved = relative_transforms(poses[np.array(rows)], np.stack(past_poses))
        transforms[rows_t, slots_t] = torch.from_numpy(moved).float()
        present[rows_t, slots_t] = True
    return MemoryView(entries, transforms, present)
