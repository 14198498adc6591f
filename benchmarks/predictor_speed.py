"""CPU speed of the predictors, and with ``--official-src`` of the official LAformer side by side.

Per preset: the training step (forward + loss + backward + Adam step) at batch ``--batch``, reported per sample, and
inference (eval, no_grad) at batch 1 and at batch ``--batch`` (per sample); medians over ``--iters`` repetitions
after ``--warmup``. With ``--official-src <checkout>/src`` (a clone of github.com/mengmengliu1998/LAformer; nothing of
it is in this repository) the official model of the same preset (the README's command: nuScenes hidden 64, 1 laneGCN
layer, K=5; Argoverse hidden 128, 3 layers, K=6; both with stage two) is timed in the same process on the same
scenes, alternating with ours measurement by measurement (the order swapped every repetition), so both see the same
background load; the ratio official / ours comes from that one run. Two threads by default.

Timings are noisy when other processes share the CPU (the load averages are printed): quote the ratios, and absolute
numbers only from an idle machine.

    python benchmarks/predictor_speed.py [--iters 10] [--warmup 3] [--presets nuscenes argoverse gru]
                                         [--official-src ~/LAformer/src]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the official adapter beside this file

from retrospect.models.base import Predictor, StepInputs  # noqa: E402
from retrospect.models.gru_predictor import GRUPredictor  # noqa: E402
from retrospect.models.laformer import LAformer  # noqa: E402
from retrospect.models.layers import count_parameters  # noqa: E402


@dataclass(frozen=True)
class Preset:
    name: str
    agents: int
    history_points: int
    lanes: int
    lane_points: int
    modes: int
    future: int
    official: bool  # the official code has this preset

    def model(self) -> Predictor:
        common = {"num_modes": self.modes, "future_len": self.future, "history_len": self.history_points - 1}
        if self.name == "nuscenes":
            return LAformer(**common, hidden_dim=64, fusion_layers=1, lane_loss_weight=0.9)
        if self.name == "argoverse":
            return LAformer(**common, hidden_dim=128, fusion_layers=3, lane_loss_weight=10.0)
        return GRUPredictor(**common, hidden_dim=32)


PRESETS = {
    "nuscenes": Preset("nuscenes", 30, 5, 80, 5, 5, 12, True),
    "argoverse": Preset("argoverse", 30, 17, 120, 5, 6, 30, True),
    "gru": Preset("gru", 30, 5, 80, 5, 5, 12, False),
}
MEASURES = ("train ms/sample", "infer b=1 ms", "infer ms/sample")


def make_inputs(p: Preset, n: int, seed: int = 0) -> StepInputs:
    """A full scene: every agent and lane real, agents moving along +x, lanes as random-walk polylines."""
    g = torch.Generator().manual_seed(seed)
    h, a = p.history_points, p.agents
    t = torch.arange(h, dtype=torch.float32) - (h - 1)
    start = torch.randn(n, a, 1, 2, generator=g) * 20
    start[:, 0] = 0.0
    vel = torch.randn(n, a, 1, 2, generator=g) * 2 + torch.tensor([8.0, 0.0])
    xy = start + vel * t[None, None, :, None] * 0.5
    yaw = torch.atan2(vel[..., 1], vel[..., 0]).expand(n, a, h)
    hist = torch.cat([xy, yaw.cos()[..., None], yaw.sin()[..., None], vel.expand(n, a, h, 2)], dim=-1)
    lanes = torch.randn(n, p.lanes, 1, 2, generator=g) * 30 + torch.cumsum(
        torch.randn(n, p.lanes, p.lane_points, 2, generator=g) * 0.3 + torch.tensor([2.0, 0.0]), dim=2
    )
    fut = torch.arange(1, p.future + 1, dtype=torch.float32)[:, None] * torch.tensor([4.0, 0.0])
    return StepInputs(
        agent_history=hist,
        agent_history_valid=torch.ones(n, a, h, dtype=torch.bool),
        agent_type=torch.randint(0, 4, (n, a), generator=g),
        agent_size=torch.rand(n, a, 2, generator=g) * 3 + 1,
        agent_mask=torch.ones(n, a, dtype=torch.bool),
        lanes=lanes,
        lane_attributes=torch.rand(n, p.lanes, 3, generator=g),
        lane_valid=torch.ones(n, p.lanes, dtype=torch.bool),
        target_future=fut.expand(n, p.future, 2).clone(),
        target_future_valid=torch.ones(n, p.future, dtype=torch.bool),
    )


def ours(p: Preset, x_batch: StepInputs, x_one: StepInputs) -> tuple[int, dict[str, Callable[[], None]]]:
    """This project's predictor of ``p``: (parameters, measure -> one repetition)."""
    torch.manual_seed(0)
    model = p.model()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)

    def train_step() -> None:
        model.train()
        opt.zero_grad(set_to_none=True)
        model.loss(model(x_batch), x_batch)["total"].backward()
        opt.step()

    def infer(x: StepInputs) -> Callable[[], None]:
        def run() -> None:
            model.eval()
            with torch.no_grad():
                model(x)

        return run

    return count_parameters(model), dict(zip(MEASURES, (train_step, infer(x_one), infer(x_batch))))


def official(code, p: Preset, x_batch: StepInputs, x_one: StepInputs) -> tuple[int, dict[str, Callable[[], None]]]:
    """The official LAformer of ``p`` on the same scenes: (parameters, measure -> one repetition)."""
    from official_laformer import OfficialModel, to_mapping

    torch.manual_seed(0)
    model = OfficialModel(code, p.name, p.modes, p.future)
    size = model.args.vector_size
    m_batch, m_one = to_mapping(x_batch, size), to_mapping(x_one, size, seed=1)
    fns = (lambda: model.train_step(m_batch), lambda: model.infer(m_one), lambda: model.infer(m_batch))
    return model.parameters(), dict(zip(MEASURES, fns))


def side_by_side(variants: dict[str, dict[str, Callable[[], None]]], iters: int, warmup: int) -> dict:
    """Median ms of every (variant, measure), the variants alternating within each repetition (order swapped every
    repetition)."""
    times: dict[tuple[str, str], list[float]] = defaultdict(list)
    names = list(variants)
    for measure in MEASURES:
        reps = iters * 3 if measure.startswith("infer") else iters
        for rep in range(warmup + reps):
            for name in names if rep % 2 == 0 else names[::-1]:
                t0 = time.perf_counter()
                variants[name][measure]()
                if rep >= warmup:
                    times[name, measure].append((time.perf_counter() - t0) * 1e3)
    return {key: statistics.median(v) for key, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS))
    ap.add_argument("--official-src", type=Path, default=None,
                    help="src/ of a checkout of github.com/mengmengliu1998/LAformer: time it side by side")  # fmt: skip
    args = ap.parse_args()
    code = None
    if args.official_src is not None:
        from official_laformer import import_official

        code = import_official(args.official_src)  # fails here, before any timing, if the path is wrong
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()[0]
    rows = []
    for name in args.presets:
        p = PRESETS[name]
        x_batch, x_one = make_inputs(p, args.batch), make_inputs(p, 1, seed=1)
        params, variants = {}, {}
        params["ours"], variants["ours"] = ours(p, x_batch, x_one)
        if code is not None and p.official:
            params["official"], variants["official"] = official(code, p, x_batch, x_one)
        ms = side_by_side(variants, args.iters, args.warmup)
        for measure in MEASURES:
            per = 1 if measure == "infer b=1 ms" else args.batch
            rows.append((name, measure, {v: ms[v, measure] / per for v in variants}, params))
    load = os.getloadavg()[0]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads on {os.cpu_count()} cores, batch {args.batch}, "
          f"median of {args.iters} (inference {3 * args.iters}) repetitions; load average before/after: "
          f"{load_before:.2f}/{load:.2f}")  # fmt: skip
    print(f"{'preset':10} {'measure':16} {'ours':>9} {'official':>9} {'official/ours':>14}   parameters (ours / official)")
    for name, measure, t, params in rows:
        off = t.get("official")
        ratio = f"{off / t['ours']:.2f}x" if off is not None else "-"
        off_s = f"{off:9.2f}" if off is not None else f"{'-':>9}"
        sizes = " / ".join(f"{params[v]:,}" for v in params)
        print(f"{name:10} {measure:16} {t['ours']:9.2f} {off_s} {ratio:>14}   {sizes}")
    if code is None:
        print("(pass --official-src <LAformer checkout>/src to time the official code side by side)")
    print("(CPU shared with other processes makes absolute numbers noisy; the ratios come from one interleaved run.)")


if __name__ == "__main__":
    from retrospect.errors import OfficialCodeError

    try:
        main()
    except OfficialCodeError as e:  # a wrong --official-src: one line, no traceback
        sys.exit(f"{type(e).__name__}: {e}")
