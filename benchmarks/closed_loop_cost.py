"""Cost of closed-loop training with retrospection vs. the same model without it, measured side by side.

Times full training steps (rollout, losses, backward, Adam) of ``head=none`` and ``head=ret_c`` (and ``ret_s``) on
the same batches of the default data, interleaved so that machine noise hits all equally; prints medians and the
ratio to ``none``. Usage: ``python benchmarks/closed_loop_cost.py [model=laformer_nuscenes] [steps=20]``.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from retrospect.config.schema import project_root, register_configs
from retrospect.train import build_datamodule, build_system


def main(argv: list[str]) -> None:
    args = dict(a.split("=", 1) for a in argv)
    steps = int(args.pop("steps", 20))
    torch.set_num_threads(int(args.pop("threads", 2)))
    register_configs()
    overrides = [f"{k}={v}" for k, v in args.items()]
    systems, batches = {}, []
    with initialize_config_dir(config_dir=str(Path(project_root()) / "conf"), version_base="1.3"):
        for head in ("none", "ret_s", "ret_c"):
            cfg = compose("train", overrides=[f"head={head}", "paths.output_dir=/tmp/bench", *overrides])
            torch.manual_seed(0)
            systems[head] = build_system(cfg)
        dm = build_datamodule(cfg.data)
    dm.prepare_data()
    dm.setup()
    loader = iter(dm.train_dataloader())
    batches = [next(loader) for _ in range(min(steps, len(dm.train_dataloader())))]
    optims = {h: torch.optim.Adam(s.parameters(), 1e-3) for h, s in systems.items()}
    times: dict[str, list[float]] = {h: [] for h in systems}
    for i, batch in enumerate(batches * 2):
        for head, system in systems.items():
            start = time.perf_counter()
            losses, *_ = system.losses(batch)
            optims[head].zero_grad()
            losses["total"].backward()
            optims[head].step()
            if i >= 2:  # warm-up
                times[head].append(time.perf_counter() - start)
    s, r = batches[0].num_scenarios, batches[0].num_steps
    base = statistics.median(times["none"])
    print(f"training step, batch {s} scenarios x {r} steps, {cfg.model._target_.rsplit('.', 1)[-1]}:")
    for head, t in times.items():
        med = statistics.median(t)
        print(f"  {head:6s} {1000 * med:8.1f} ms/step  {1000 * med / (s * r):6.2f} ms/step-sample  "
              f"ratio to none {med / base:5.2f}")  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
