"""The masked error buffer (paper, Sec. III-B): the B most recent rollout steps' prediction, ground truth, error.

At rollout step r the entry of step r-j (j = 1..B) is expressed in step r's frame. Of its F future points only
those already measured at step r are present: the first ``j * stride`` (time is counted in source timesteps, and
rollout steps are ``stride`` timesteps apart). Everything else is zero and flagged missing, so no ground truth
beyond step r's current time ever reaches a head.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from retrospect.data.geometry import apply_transform

#: Per-point features of a buffer entry.
ENTRY_FEATURES = ("pred_x", "pred_y", "gt_x", "gt_y", "err_x", "err_y", "err_norm", "measured")


@dataclass
class BufferView:
    """What a head sees at one rollout step.

    features (S, B, F, 8) ``ENTRY_FEATURES``, zero where not measured; present (S, B) bool: the step r-j exists
    (False in the first steps of a rollout); slot j-1 holds step r-j, most recent first.
    """

    features: torch.Tensor
    present: torch.Tensor

    @property
    def num_slots(self) -> int:
        """B: the buffer steps the view holds (the system's buffer length)."""
        return self.present.shape[1]

    def feature(self, name: str) -> torch.Tensor:
        """(S, B, F) one of ``ENTRY_FEATURES`` by name."""
        return self.features[..., ENTRY_FEATURES.index(name)]

    @property
    def predictions(self) -> torch.Tensor:
        """(S, B, F, 2) the stored predictions, in the viewing step's frame (zero where not measured)."""
        return torch.stack([self.feature("pred_x"), self.feature("pred_y")], -1)

    @property
    def measured(self) -> torch.Tensor:
        """(S, B, F) bool: the point had been measured by the viewing step."""
        return self.feature("measured") > 0


def measured_mask(future_len: int, size: int, stride: int, device=None) -> torch.Tensor:
    """(B, F) bool: point f (0-based) of the entry j steps back is measured iff f < j * stride."""
    j = torch.arange(1, size + 1, device=device)[:, None]
    f = torch.arange(future_len, device=device)[None, :]
    return f < j * stride


def entry_features(prediction: torch.Tensor, truth: torch.Tensor, measured: torch.Tensor) -> torch.Tensor:
    """One buffer entry per sample: prediction and truth (..., F, 2), both already in the viewing step's frame, and
    ``measured`` (..., F) bool -> (..., F, 8) ``ENTRY_FEATURES``, zero wherever a point is not measured. Shared by
    the offline buffer and the streaming predictor (``retrospect.streaming``), so both build the same features."""
    m = measured.to(prediction.dtype)[..., None]
    err = prediction - truth
    return torch.cat([prediction, truth, err, err.norm(dim=-1, keepdim=True), torch.ones_like(m)], -1) * m


class ErrorBuffer:
    """Rolling store of the last ``size`` steps of one rollout batch; ``view(r)`` builds the head's input."""

    def __init__(self, size: int, transforms: torch.Tensor, stride: int):
        """transforms (S, R, R, 3, 3): [s, i, j] maps step-j frame coordinates into step i's frame."""
        self.size, self.transforms, self.stride = size, transforms, stride
        self.predictions: list[torch.Tensor] = []  # per step (S, F, 2), own frame
        self.truths: list[torch.Tensor] = []  # per step (S, F, 2), own frame
        self.truth_valid: list[torch.Tensor] = []  # per step (S, F) bool

    def push(self, prediction: torch.Tensor, truth: torch.Tensor, truth_valid: torch.Tensor) -> None:
        self.predictions.append(prediction)
        self.truths.append(truth)
        self.truth_valid.append(truth_valid)

    def view(self, step: int) -> BufferView:
        s = self.transforms.shape[0]
        f = self.truths[0].shape[1] if self.truths else None
        b = self.size
        if f is None:  # nothing pushed yet
            raise ValueError("ErrorBuffer.view needs the future length; push at least one step or use empty_view")
        device, dtype = self.truths[0].device, self.truths[0].dtype
        feats = torch.zeros(s, b, f, len(ENTRY_FEATURES), device=device, dtype=dtype)
        present = torch.zeros(s, b, dtype=torch.bool, device=device)
        measured = measured_mask(f, b, self.stride, device)
        for j in range(1, b + 1):
            past = step - j
            if past < 0:
                break
            tf = self.transforms[:, step, past]  # (S, 3, 3)
            pred = apply_transform(self.predictions[past], tf)
            gt = apply_transform(self.truths[past], tf)
            feats[:, j - 1] = entry_features(pred, gt, measured[j - 1][None, :] & self.truth_valid[past])
            present[:, j - 1] = True
        return BufferView(feats, present)

    @staticmethod
    def empty_view(num_scenarios: int, size: int, future_len: int, device=None, dtype=torch.float32) -> BufferView:
        return BufferView(
            torch.zeros(num_scenarios, size, future_len, len(ENTRY_FEATURES), device=device, dtype=dtype),
            torch.zeros(num_scenarios, size, dtype=torch.bool, device=device),
        )
