"""CPU speed of the predictors against the official LAformer's timings on the same machine type.

Per preset: the training step (forward + loss + backward + Adam step) at batch 32, reported per sample, and the
batch-1 inference time (eval, no_grad); medians over ``--iters`` iterations after ``--warmup``. Two threads, as the
reference numbers were taken. Timings are noisy when other processes share the CPU; rerun on an idle machine for
numbers to quote.

    python benchmarks/predictor_speed.py [--iters 10] [--warmup 3] [--presets nuscenes argoverse gru]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import dataclass

import torch

from retrospect.models.base import Predictor, StepInputs
from retrospect.models.gru_predictor import GRUPredictor
from retrospect.models.laformer import LAformer
from retrospect.models.layers import count_parameters


@dataclass(frozen=True)
class Preset:
    name: str
    agents: int
    history_points: int
    lanes: int
    lane_points: int
    modes: int
    future: int
    ref_train_ms: float | None  # official LAformer, per sample at batch 32
    ref_infer_ms: float | None  # official LAformer, batch 1

    def model(self) -> Predictor:
        common = {"num_modes": self.modes, "future_len": self.future, "history_len": self.history_points - 1}
        if self.name == "nuscenes":
            return LAformer(**common, hidden_dim=64, fusion_layers=1, lane_loss_weight=0.9)
        if self.name == "argoverse":
            return LAformer(**common, hidden_dim=128, fusion_layers=3, lane_loss_weight=10.0)
        return GRUPredictor(**common, hidden_dim=32)


PRESETS = {
    "nuscenes": Preset("nuscenes", 30, 5, 80, 5, 5, 12, 14.7, 10.6),
    "argoverse": Preset("argoverse", 30, 17, 120, 5, 6, 30, 68.2, 27.5),
    "gru": Preset("gru", 30, 5, 80, 5, 5, 12, None, None),
}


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


def median_ms(fn, iters: int, warmup: int) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(iters):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def bench(p: Preset, batch: int, iters: int, warmup: int) -> dict:
    torch.manual_seed(0)
    model = p.model()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    x_train, x_one = make_inputs(p, batch), make_inputs(p, 1, seed=1)

    def train_step() -> None:
        model.train()
        opt.zero_grad(set_to_none=True)
        model.loss(model(x_train), x_train)["total"].backward()
        opt.step()

    def infer() -> None:
        model.eval()
        with torch.no_grad():
            model(x_one)

    train = median_ms(train_step, iters, warmup) / batch
    inf = median_ms(infer, iters * 3, warmup)
    return {"name": p.name, "params": count_parameters(model), "train": train, "infer": inf, "p": p}


def fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:7.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS))
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()[0]
    rows = [bench(PRESETS[name], args.batch, args.iters, args.warmup) for name in args.presets]
    load = os.getloadavg()[0]
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads on {os.cpu_count()} cores, batch {args.batch}, "
        f"median of {args.iters}; load average before/after: {load_before:.2f}/{load:.2f}"
    )
    print(
        f"{'preset':10} {'params':>10} {'train ms/sample':>16} {'(official)':>10} {'infer ms b=1':>13} {'(official)':>10}"
    )
    for r in rows:
        p = r["p"]
        print(
            f"{r['name']:10} {r['params']:>10,} {fmt(r['train']):>16} {fmt(p.ref_train_ms):>10} "
            f"{fmt(r['infer']):>13} {fmt(p.ref_infer_ms):>10}"
        )
    print("(CPU shared with other processes makes these noisy; compare on an idle machine.)")


if __name__ == "__main__":
    main()
