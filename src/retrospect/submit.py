"""``python -m retrospect.submit ckpt_path=PATH [split=val|test] [format=...] [out=FILE] [buffer=rollout|blank]``.

Writes a benchmark's submission file from a checkpoint: the nuScenes prediction challenge JSON (``data=nuscenes``),
the Argoverse 2 motion forecasting parquet (``data=argoverse2``) or the Argoverse 1.1 forecasting h5
(``data=argoverse`` / ``argoverse_openloop``), with ``submission_summary.json`` beside it (counts written, missing
and discarded by reason). The data config follows ``retrospect.eval``: the checkpoint's stored one with the command
line's ``data.*`` overrides on top. What is predicted (``retrospect.submission.samples``): the last rollout step,
whose current time is the benchmark's observation end; Argoverse samples are cut from the observed frames alone, so
a test split (e.g. ``+data.source.split_dirs.test=test split=test``) works like val. ``buffer=rollout`` fills the
retrospection buffer from the rollout's earlier steps, ``blank`` runs the head at that one step with an empty
buffer (refinement only); the default is the benchmark's (``submission.benchmarks``: blank on nuScenes, whose
challenge allows 2 s of history).
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

from omegaconf import DictConfig

from retrospect.config.schema import register_configs
from retrospect.data.datamodule import data_source
from retrospect.data.rollout import DiscardCounter, RolloutSpec
from retrospect.errors import SubmissionError
from retrospect.eval import checkpoint_command, open_checkpoint
from retrospect.submission import av1_h5, av2_parquet, nuscenes_json
from retrospect.submission.benchmarks import benchmark_of, check_timing
from retrospect.submission.forecasts import forecasts
from retrospect.submission.samples import submission_rollouts
from retrospect.utils.run_info import write_summary

log = logging.getLogger("retrospect.submit")
register_configs()
WRITERS = {"nuscenes": nuscenes_json, "argoverse2": av2_parquet, "argoverse1": av1_h5}


def split_size(source, benchmark, split: str) -> int:
    """What the split asks a submission for: its challenge tokens (nuScenes) or its scenarios / sequences."""
    return len(source.tokens(split)) if benchmark.name == "nuscenes" else len(source.items(split))


def run(cfg: DictConfig, overrides: list[str] | None = None) -> dict:
    system, data = open_checkpoint(cfg, overrides or [])
    benchmark = benchmark_of(data, cfg.format)
    check_timing(benchmark, data, system.num_modes)
    buffer = (cfg.buffer or benchmark.buffer) if system.head is not None else "none"
    if benchmark.name == "nuscenes" and buffer == "rollout":
        log.warning("buffer=rollout: the head reads the rollout's earlier steps, whose histories reach %s s before the "
                    "token; the nuScenes challenge allows 2 s (buffer=blank)",
                    (data["history"] + (data["steps"] - 1) * data["stride"]) * data["dt"])  # fmt: skip
    spec = RolloutSpec.of(data)
    if buffer != "rollout":  # one step: its predictions are those of a rollout's last step with an empty buffer
        spec = dataclasses.replace(spec, steps=1)
    source = data_source(data["source"], data["dt"])
    discards = DiscardCounter()
    samples = submission_rollouts(source, benchmark, cfg.split, spec, discards)
    predicted = list(forecasts(system, samples, spec, cfg.batch_size, blank_buffer=buffer == "blank"))
    if not predicted:
        raise SubmissionError(f"data '{data['name']}' split '{cfg.split}' gave no sample to predict (discarded: "
                              f"{discards.report()}); check data.source and split")  # fmt: skip
    out = Path(cfg.out) if cfg.out else Path(cfg.paths.output_dir) / f"submission{benchmark.suffix}"
    written = WRITERS[benchmark.name].write(predicted, out)
    expected = split_size(source, benchmark, cfg.split)
    summary = {
        "benchmark": benchmark.title, "format": benchmark.format, "file": str(out), "split": cfg.split,
        "checkpoint": str(cfg.ckpt_path), "dataset": data["name"], "head": system.head_name, "K": system.num_modes,
        "buffer": buffer, "rollout_steps": spec.steps, "predicted_step": "last", "written": written,
        "split_size": expected, "missing": max(expected - written, 0), "discards": dict(discards),
    }  # fmt: skip
    if summary["missing"]:
        log.warning("%d of %d %s of split '%s' have no prediction (discarded: %s): the benchmark expects all",
                    summary["missing"], expected, "tokens" if benchmark.name == "nuscenes" else "scenarios",
                    cfg.split, discards.report())  # fmt: skip
    write_summary(out.with_name(f"{out.stem}_summary.json"), summary)
    print(f"submission: {out}")
    return summary


main = checkpoint_command("submit", run)


if __name__ == "__main__":
    main()
