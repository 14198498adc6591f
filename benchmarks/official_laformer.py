"""The official LAformer (github.com/mengmengliu1998/LAformer), imported from a checkout's ``src/`` and fed the same
scenes as this project's predictor, for side-by-side timing in ``predictor_speed.py``. Nothing of it is copied here.

The official model reads argparse ``Args`` (``utils_files/config.py``) and one dict per sample (its preprocessed
"mapping"): ``matrix`` (one row of ``vector_size`` features per vector, agents first), ``polyline_spans`` (a slice of
rows per polyline), ``map_start_polyline_idx`` (the first lane polyline), ``labels`` (T_f, 2), ``labels_is_valid``
(T_f,), ``dense_lane_labels`` (T_f,), ``past_traj`` (T, 2) and the scene origin ``cent_x``, ``cent_y``, ``angle``.
Each of our agents becomes a polyline of H vectors and each lane segment one of P - 1, the sequence lengths our
encoders run over, so both models see the same numbers of polylines and GRU steps.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
import torch

from retrospect.errors import OfficialCodeError
from retrospect.models.base import StepInputs

REPOSITORY = "https://github.com/mengmengliu1998/LAformer"
REQUIRED_FILES = ("model_main.py", "modeling/vectornet.py", "modeling/laplace_decoder.py",
                  "modeling/motion_refinement.py", "modeling/global_graph.py", "utils_files/config.py",
                  "utils_files/utils.py", "utils_files/loss.py")  # fmt: skip
COMMON = ["semantic_lane", "direction", "step_lane_score", "enhance_global_graph", "point_level-4-3", "stage_two"]
#: The official README's training commands of each preset (stage two: the refinement our presets include).
ARGS = {
    "nuscenes": ["--hidden_size", "64", "--topk", "2", "--lane_loss_weight", "0.9", "--other_params", *COMMON,
                 "nuscenes", "nuscenes_mode_num=5"],
    "argoverse": ["--hidden_size", "128", "--topk", "2", "--lane_loss_weight", "10", "--future_frame_num", "30",
                  "--mode_num", "6", "--other_params", *COMMON],
}  # fmt: skip


@dataclass
class OfficialCode:
    """The imported modules of a checkout: ``config`` (argparse options), ``utils`` (module-global ``args``),
    ``model_main`` (``ModelMain``)."""

    src: Path
    config: ModuleType
    utils: ModuleType
    model_main: ModuleType


def import_official(src: str | Path) -> OfficialCode:
    """Import the official code from ``src`` (the ``src/`` folder of a checkout); ``OfficialCodeError`` says what
    is wrong with the path or which package its code lacks."""
    where = f"--official-src {src}"
    path = Path(src).expanduser().resolve()
    if not path.is_dir():
        raise OfficialCodeError(f"{where}: no such directory; pass the src/ folder of a checkout of {REPOSITORY}")
    missing = [f for f in REQUIRED_FILES if not (path / f).is_file()]
    if missing:
        hint = " (that looks like the checkout itself: pass its src/)" if (path / "src" / "model_main.py").is_file() else ""
        raise OfficialCodeError(f"{where}: not the src/ of the official LAformer, it lacks {missing}{hint}; clone "
                                f"{REPOSITORY} and pass <checkout>/src")  # fmt: skip
    loaded = [m for m in ("model_main", "modeling", "utils_files") if m in sys.modules]
    if loaded:
        raise OfficialCodeError(f"{where}: modules named {loaded} are already imported in this process; import the "
                                "official code once, in a fresh process")  # fmt: skip
    sys.path.insert(0, str(path))
    try:
        modules = [importlib.import_module(m) for m in ("utils_files.config", "utils_files.utils", "model_main")]
    except ImportError as e:
        for name in [m for m in sys.modules if m.split(".")[0] in ("model_main", "modeling", "utils_files")]:
            del sys.modules[name]  # a half-imported checkout: gone, so a fixed one can be imported
        raise OfficialCodeError(f"{where}: its code does not import ({e}); install what its requirements.txt lists "
                                f"and this environment lacks (pip install {e.name or '...'})") from e  # fmt: skip
    finally:
        sys.path.remove(str(path))
    return OfficialCode(path, *modules)


def official_args(code: OfficialCode, preset: str, modes: int, future: int) -> argparse.Namespace:
    """The README command's ``Args`` of ``preset``, as ``utils.init`` turns them (``other_params`` into a dict, the
    nuScenes modes and horizon), without its side effects (output folders, a copy of src/, log files)."""
    parser = argparse.ArgumentParser()
    code.config.add_argument(parser)
    args = parser.parse_args(ARGS[preset])
    params = {}
    for p in args.other_params:
        key, eq, value = p.partition("=")
        params[key] = (int(value) if value.isdigit() else value) if eq else True
    args.other_params = params
    if "nuscenes" in params:
        args.mode_num, args.future_frame_num = params["nuscenes_mode_num"], 12
    if (args.mode_num, args.future_frame_num) != (modes, future):
        raise OfficialCodeError(f"preset {preset}: the official command gives {args.mode_num} modes and "
                                f"{args.future_frame_num} future steps, the preset {modes} and {future}")  # fmt: skip
    args.do_train = args.do_eval = False  # while building: do_train would make stage two load a stage-one checkpoint
    code.utils.args = args
    return args


class OfficialModel:
    """The official ``ModelMain`` of ``preset`` with its ``Args``; ``train_step`` / ``infer`` run it the way its
    train.py (loss, backward, Adam) and eval.py (``do_eval``: outputs in world coordinates) do."""

    def __init__(self, code: OfficialCode, preset: str, modes: int, future: int) -> None:
        self.code = code
        self.args = official_args(code, preset, modes, future)
        try:
            self.model = code.model_main.ModelMain(self.args)
        except Exception as e:  # noqa: BLE001 - a checkout of another version: say so, with the cause
            raise OfficialCodeError(f"--official-src {code.src}: ModelMain does not build with the README's "
                                    f"{preset} options ({type(e).__name__}: {e})") from e  # fmt: skip
        self.device = torch.device("cpu")
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=1e-3)

    def parameters(self) -> int:
        return sum(p.numel() for p in self.model.parameters() if p.requires_grad)

    def _mode(self, train: bool) -> None:
        self.code.utils.args = self.args  # module-global in the official code
        self.args.do_train, self.args.do_eval = train, not train
        self.model.train(train)

    def train_step(self, mapping: list[dict]) -> None:
        self._mode(True)
        self.optimizer.zero_grad(set_to_none=True)
        loss, _, _ = self.model(mapping, self.device)
        loss.backward()
        self.optimizer.step()

    def infer(self, mapping: list[dict]) -> None:
        self._mode(False)
        with torch.no_grad():
            self.model(mapping, self.device)


def to_mapping(inputs: StepInputs, vector_size: int, seed: int = 0) -> list[dict]:
    """Our inputs as the official per-sample dicts: agent vectors (previous xy, xy, cos, sin, vx, vy, type, size) and
    lane vectors (start, end, attributes), zero-padded to ``vector_size``; dense lane labels drawn at random."""
    rng = np.random.default_rng(seed)
    hist, lanes = inputs.agent_history.numpy(), inputs.lanes.numpy()
    n, a, h, _ = hist.shape
    _, l, p, _ = lanes.shape
    out = []
    for i in range(n):
        xy = hist[i, :, :, :2]
        prev = np.concatenate([xy[:, :1], xy[:, :-1]], 1)
        static = np.concatenate([inputs.agent_type[i].numpy()[:, None], inputs.agent_size[i].numpy()], -1)
        agents = np.concatenate([prev, hist[i], np.repeat(static[:, None], h, 1)], -1).reshape(a * h, -1)
        attr = np.repeat(inputs.lane_attributes[i].numpy()[:, None], p - 1, 1)
        vectors = np.concatenate([lanes[i, :, :-1], lanes[i, :, 1:], attr], -1).reshape(l * (p - 1), -1)
        matrix = np.zeros((len(agents) + len(vectors), vector_size), np.float32)
        matrix[: len(agents), : agents.shape[1]] = agents
        matrix[len(agents) :, : vectors.shape[1]] = vectors
        spans = [slice(j * h, (j + 1) * h) for j in range(a)]
        spans += [slice(a * h + j * (p - 1), a * h + (j + 1) * (p - 1)) for j in range(l)]
        f = inputs.target_future.shape[1]
        out.append({
            "matrix": matrix, "polyline_spans": spans, "map_start_polyline_idx": a,
            "labels": inputs.target_future[i].numpy(), "labels_is_valid": np.ones(f, np.int64),
            "dense_lane_labels": rng.integers(0, l, f), "past_traj": xy[0], "cent_x": 0.0, "cent_y": 0.0, "angle": 0.0,
        })  # fmt: skip
    return out
