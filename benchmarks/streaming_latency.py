"""Latency of one live step of ``StreamingPredictor`` with 1, 8 and 32 targets due at once.

The nuScenes LAformer preset (conf/model/laformer_nuscenes.yaml: hidden 64, K=5) with Ret-C (B=6), random weights,
at the SUMO / nuScenes timing (2 Hz, T_h=4, T_f=12, stride 1), on a synthetic roundabout of 4 ring lanes and 4 spokes
(~80 lane segments within 50 m of a target) with 40 vehicles driving on the rings (~30 context agents per target).
Every target is due at every frame; the first ``--warmup`` steps fill the buffers. Per step: median and p99 of the
whole ``step(frame)``, and the median split into its parts (inputs, predictor, buffer view, head, rest).

Variants (``--runtimes``): ``eager`` and ``torchscript`` (``StreamingPredictor(runtime="torchscript")``: predictor and
head as frozen TorchScript traces, ``streaming/runtime.py``); with ``--compile`` also ``inductor``: both under
``torch.compile`` with a C++ wrapper, RNNs traced (``allow_rnn``) and no guards on module attributes, the settings
under which it was fastest (each new input shape compiles for minutes; the warm-up is left out of the timings). The
variants run the same frames side by side, alternating frame by frame (the order swapped every frame), so they see
the same background load; their ratios come from that one run. ``--profile``: the top operators of torch.profiler
(eager).

Timings are noisy when other processes share the CPU (note the load averages printed): quote the ratios, and
absolute numbers only from an idle machine.

    python benchmarks/streaming_latency.py [--threads 2] [--targets 1 8 32] [--frames 40] [--runtimes eager torchscript]
                                           [--profile] [--compile]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

import retrospect.streaming.predictor as live
from retrospect.data.scenario import LANE_ATTRIBUTES, AgentType, LaneMap
from retrospect.heads.ret_c import RetCConfig
from retrospect.streaming.predictor import StreamingPredictor, TargetPolicy, spec_from_data_config
from retrospect.streaming.state import Frame
from retrospect.systems.closed_loop import ClosedLoopSystem

ROOT = Path(__file__).resolve().parents[1]
DATA = {"history": 4, "future": 12, "steps": 7, "stride": 1, "agent_radius": 50.0, "max_agents": 32,
        "lane_radius": 50.0, "max_lanes": 80}  # fmt: skip
RINGS = (12.0, 22.0, 32.0, 42.0)  # m
DT = 0.5


def build_system(k: int = 5, b: int = 6) -> ClosedLoopSystem:
    model = OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "model" / "laformer_nuscenes.yaml"))
    model = {key: v for key, v in model.items() if key != "defaults" and not str(v).startswith("${")}
    model.update(num_modes=k, future_len=DATA["future"], history_len=DATA["history"])
    head = dataclasses.asdict(RetCConfig())
    torch.manual_seed(0)
    system = ClosedLoopSystem(model=model, head=head, buffer_size=b, num_steps=DATA["steps"],
                              optimizer={}, scheduler=None, buffer={},
                              metrics={"min_criterion": "ADE", "miss_criterion": "FDE", "miss_threshold": 2.0})  # fmt: skip
    torch.nn.init.normal_(system.head.out.weight, std=0.05)
    return system.eval()


def roundabout() -> LaneMap:
    lines = [np.stack([r * np.cos(a), r * np.sin(a)], -1) for r in RINGS for a in [np.linspace(0, 2 * np.pi, 73)]]
    lines += [np.outer(np.linspace(5, 50, 10), [np.cos(a), np.sin(a)]) for a in np.arange(4) * np.pi / 2]
    attrs = np.zeros((len(lines), len(LANE_ATTRIBUTES)), np.float32)
    return LaneMap(lines, attrs, [f"lane{i}" for i in range(len(lines))])


def frames(num_agents: int, count: int, seed: int = 0):
    """Vehicles circling on the rings at 6-12 m/s."""
    rng = np.random.default_rng(seed)
    radius = rng.choice(RINGS, num_agents)
    phase = rng.uniform(0, 2 * np.pi, num_agents)
    omega = rng.uniform(6, 12, num_agents) / radius
    ids = [f"car{i}" for i in range(num_agents)]
    for t in range(count):
        a = phase + omega * t * DT
        xy = np.stack([radius * np.cos(a), radius * np.sin(a)], -1)
        heading = a + np.pi / 2
        vel = (omega * radius)[:, None] * np.stack([np.cos(heading), np.sin(heading)], -1)
        yield Frame(t, ids, xy, heading, vel, np.full(num_agents, int(AgentType.VEHICLE)), np.tile([[4.5, 1.9]], (num_agents, 1)))


class PartTimer:
    """Sums the seconds of the parts of a step: the module functions a step calls, and each attached system's
    predictor and head."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)
        live.step_views = self.timed("inputs", live.step_views)
        live.live_buffer_view = self.timed("buffer view", live.live_buffer_view)

    def attach(self, predictor: StreamingPredictor) -> None:
        predictor.run_predictor = self.timed("predictor", predictor.run_predictor)
        predictor.run_head = self.timed("head", predictor.run_head)

    def timed(self, name, fn):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[name] += time.perf_counter() - t0

        return wrapper


def run(variants: dict[str, StreamingPredictor], timer: PartTimer, targets: int, agents: int, count: int,
        warmup: int) -> dict[str, dict]:  # fmt: skip
    """Step every variant through the same frames, alternating frame by frame; -> name -> median, p99, parts."""
    steps, parts = defaultdict(list), defaultdict(lambda: defaultdict(list))
    for p in variants.values():
        p.policy = TargetPolicy("ids", tuple(f"car{i}" for i in range(targets)))
        p.reset()
    names = list(variants)
    for frame in frames(agents, count):
        for name in names if frame.index % 2 == 0 else names[::-1]:
            timer.seconds.clear()
            t0 = time.perf_counter()
            out = variants[name].step(frame)
            dt = time.perf_counter() - t0
            if out and frame.index >= warmup:
                assert len(out) == targets
                steps[name].append(dt)
                for k, v in timer.seconds.items():
                    parts[name][k].append(v)
                parts[name]["rest"].append(dt - sum(timer.seconds.values()))
    result = {}
    for name in names:
        ms = np.asarray(steps[name]) * 1e3
        result[name] = {"targets": targets, "median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
                        "parts": {k: float(np.median(v)) * 1e3 for k, v in parts[name].items()}}  # fmt: skip
    return result


def inductor(predictor: StreamingPredictor) -> StreamingPredictor:
    """``predictor`` with its networks under ``torch.compile`` (the settings under which it was fastest here)."""
    options = {"cpp_wrapper": True, "guard_filter_fn": torch.compiler.skip_guard_on_all_nn_modules_unsafe}

    def compiled(module):
        fn = torch.compile(module, options=options)

        def call(*args):
            with torch._dynamo.config.patch(allow_rnn=True):  # else every GRU is a graph break
                return fn(*args)

        return call

    predictor.run_predictor, predictor.run_head = compiled(predictor.run_predictor), compiled(predictor.run_head)
    return predictor


def profile(predictor: StreamingPredictor, targets: int, agents: int, rows: int = 15) -> str:
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    predictor.policy = TargetPolicy("ids", tuple(f"car{i}" for i in range(targets)))
    predictor.reset()
    stream = frames(agents, 20)
    for frame in list(stream)[:10]:
        predictor.step(frame)
    with torch_profile(activities=[ProfilerActivity.CPU]) as prof:
        for frame in frames(agents, 20):
            if frame.index >= 10:
                predictor.step(frame)
    return prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--targets", type=int, nargs="+", default=[1, 8, 32])
    ap.add_argument("--agents", type=int, default=40)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--runtimes", nargs="+", default=list(live.RUNTIMES), choices=list(live.RUNTIMES))
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--compile", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()[0]
    timer = PartTimer()
    variants = {r: StreamingPredictor(build_system(), spec_from_data_config(DATA), runtime=r) for r in args.runtimes}
    if args.compile:
        variants["inductor"] = inductor(StreamingPredictor(build_system(), spec_from_data_config(DATA)))
    for p in variants.values():
        p.set_map(roundabout())
        timer.attach(p)
    t0 = time.perf_counter()
    for n in args.targets:  # traces and compiled graphs for each input shape, outside the timings
        run(variants, timer, n, args.agents, args.warmup + 3, args.warmup)
    warm = time.perf_counter() - t0
    results = defaultdict(list)
    for n in args.targets:
        for name, r in run(variants, timer, n, args.agents, args.frames, args.warmup).items():
            results[name].append(r)
    load = os.getloadavg()[0]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads on {os.cpu_count()} cores, "
          f"{args.agents} agents, {args.frames - args.warmup} measured steps; warm-up {warm:.0f} s; load average "
          f"before/after: {load_before:.2f}/{load:.2f}")  # fmt: skip
    names = list(next(iter(results.values()))[0]["parts"])
    base = next(iter(results))
    header = f"{'variant':11} {'targets':>7} {'median ms':>10} {'p99 ms':>8} {'ms/target':>10} {'vs ' + base:>10}  "
    print(header + "  ".join(f"{n:>11}" for n in names))
    for name, rows in results.items():
        for r, b in zip(rows, results[base]):
            cells = "  ".join(f"{r['parts'].get(n, 0.0):>11.2f}" for n in names)
            print(f"{name:11} {r['targets']:>7} {r['median']:>10.2f} {r['p99']:>8.2f} {r['median'] / r['targets']:>10.2f} "
                  f"{r['median'] / b['median']:>9.2f}x  {cells}")  # fmt: skip
    if args.profile:
        for n in (args.targets[0], args.targets[-1]):
            print(f"\ntorch.profiler, {base}, {n} target(s), 10 steps, by self CPU time:")
            print(profile(variants[base], n, args.agents))
    print("(parts: medians of each part over the steps, so they need not add up to the median step)")


if __name__ == "__main__":
    main()
