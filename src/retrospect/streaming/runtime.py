"""An optional compiled runtime for the live step: the predictor and the head as frozen TorchScript traces.

At batch 1 a LAformer forward is some 4,000 small operator calls; in eager mode each also pays Python (module calls,
argument parsing), which a trace does not, and freezing folds the weights in as constants (pre-transposed, no
attribute look-ups). The same ATen kernels run, so the outputs equal the eager ones to float rounding (freezing may
regroup a product: a few 1e-6 m). ``runtime="torchscript"`` of ``StreamingPredictor`` uses it; the eager modules
and their state dicts are untouched.

A trace records one path through the Python code: branches on sizes (one key skips attention, top-k over fewer
lanes than k, an empty lane set) are fixed in it. So each *regime* of input sizes gets its own trace, made the first
time one is seen (under a second): sizes up to ``EXACT_SIZES`` (or the module's ``topk``, if larger) count exactly,
larger ones alike (the models' size branches are "one key", "no lanes" and "fewer lanes than top-k"), and non-tensor
inputs (ints, absent ``None`` fields) by value. The leading dimension is the batch of targets: no branch depends on
it, so one trace serves every number of targets. A trace holds some 15-20 MB (its TorchScript modules and graphs,
LAformer nuScenes preset); the ``max_traces`` most recently used are kept. The weights are frozen into each trace:
build a new runtime after changing them.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections import OrderedDict
from typing import Any, Callable

import torch
from torch import nn

EXACT_SIZES = 4
MAX_TRACES = 16


def flatten(obj: Any) -> tuple[list[torch.Tensor], Any]:
    """Tensors of a nest of dataclasses, dicts, tuples and lists -> (tensors, spec); other values stay in the spec."""
    tensors: list[torch.Tensor] = []

    def walk(x):
        if isinstance(x, torch.Tensor):
            tensors.append(x)
            return ("tensor", len(tensors) - 1)
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            return ("dataclass", type(x), tuple((f.name, walk(getattr(x, f.name))) for f in dataclasses.fields(x)))
        if isinstance(x, dict):
            return ("dict", tuple((k, walk(v)) for k, v in x.items()))
        if isinstance(x, (tuple, list)):
            return (type(x).__name__, tuple(walk(v) for v in x))
        return ("value", x)

    return tensors, walk(obj)


def unflatten(spec: Any, tensors: list[torch.Tensor] | tuple[torch.Tensor, ...]) -> Any:
    kind = spec[0]
    if kind == "tensor":
        return tensors[spec[1]]
    if kind == "dataclass":
        return spec[1](**{name: unflatten(s, tensors) for name, s in spec[2]})
    if kind == "dict":
        return {k: unflatten(s, tensors) for k, s in spec[1]}
    if kind in ("tuple", "list"):
        items = [unflatten(s, tensors) for s in spec[1]]
        return tuple(items) if kind == "tuple" else items
    return spec[1]


def regime(tensors: list[torch.Tensor], spec: Any, exact: int = EXACT_SIZES) -> tuple:
    """What a trace is specialised to: the input structure and values, dtypes, and the sizes after the leading
    (batch) one (exact up to ``exact``, ``-1`` above)."""
    sizes = tuple((t.dtype, t.dim(), tuple(s if s <= exact else -1 for s in t.shape[1:])) for t in tensors)
    return spec, sizes


class _Flat(nn.Module):
    """``module(*args)`` with the arguments and the result as flat tensor tuples (what a trace takes and gives)."""

    def __init__(self, module: nn.Module, in_spec: Any):
        super().__init__()
        self.module, self.in_spec, self.out_spec = module, in_spec, None

    def forward(self, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out, self.out_spec = flatten(self.module(*unflatten(self.in_spec, tensors)))
        return tuple(out)


class TracedModule:
    """``module`` (in eval mode, never trained again) called through frozen TorchScript traces, one per regime (the
    ``max_traces`` most recently used are kept)."""

    def __init__(self, module: nn.Module, max_traces: int = MAX_TRACES):
        self.module, self.max_traces = module, max_traces
        self.exact = max(EXACT_SIZES, int(getattr(module, "topk", 0)))
        self.traces: OrderedDict[tuple, tuple[Callable, Any]] = OrderedDict()

    def __call__(self, *args: Any) -> Any:
        tensors, spec = flatten(args)
        key = regime(tensors, spec, self.exact)
        if key in self.traces:
            self.traces.move_to_end(key)
        else:
            self.traces[key] = self._trace(tensors, spec)
            if len(self.traces) > self.max_traces:
                self.traces.popitem(last=False)
        fn, out_spec = self.traces[key]
        return unflatten(out_spec, fn(*tensors))

    def _trace(self, tensors: list[torch.Tensor], spec: Any) -> tuple[Callable, Any]:
        flat = _Flat(self.module, spec).eval()
        with warnings.catch_warnings():  # the tracer's notes on Python ints taken from sizes: the regimes cover them
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            traced = torch.jit.trace(flat, tuple(tensors), check_trace=False)
        return torch.jit.freeze(traced), flat.out_spec
