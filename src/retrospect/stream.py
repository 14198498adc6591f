"""``python -m retrospect.stream ckpt_path=PATH [data=interaction] [realtime=true] [recording=0] [max_frames=600]``.

Replays one recording of the validation split frame by frame through ``retrospect.streaming.StreamingPredictor`` (the
checkpoint's predictor and head, its training-time preprocessing), as fast as possible or at the recording's pace,
and reports throughput and per-step latency (median, p99) in ``stream.json`` of its run dir, with an animation of
the live predictions and their error buffers. The data config follows ``retrospect.eval``: the checkpoint's stored
one with the command line's ``data.*`` overrides on top, or another data set with ``data=<name>``.
"""

from __future__ import annotations

import itertools
import logging
from pathlib import Path

import torch
from omegaconf import DictConfig

from retrospect.config.schema import register_configs
from retrospect.data.datamodule import data_source
from retrospect.errors import StreamingConfigError
from retrospect.eval import checkpoint_command, open_checkpoint
from retrospect.streaming.animation import AnimationRecorder, render
from retrospect.streaming.predictor import StreamingPredictor, TargetPolicy, spec_from_data_config
from retrospect.streaming.replay import replay, source_recordings
from retrospect.utils.run_info import write_summary

log = logging.getLogger("retrospect.stream")
register_configs()


def run(cfg: DictConfig, overrides: list[str] | None = None) -> dict:
    system, data = open_checkpoint(cfg, overrides or [])
    policy = TargetPolicy(cfg.targets, tuple(str(i) for i in cfg.target_ids), cfg.min_speed)
    predictor = StreamingPredictor(system, spec_from_data_config(data), policy, cfg.runtime)

    source = data_source(data["source"], data["dt"])
    recording = next(itertools.islice(source_recordings(source, cfg.split, data.get("seed", 0)), cfg.recording, None), None)
    if recording is None:
        raise StreamingConfigError(f"recording={cfg.recording}: data '{data['name']}' split '{cfg.split}' has fewer "
                                   "recordings; pick a smaller index")  # fmt: skip
    stop = None if cfg.max_frames is None else cfg.start + cfg.max_frames
    anim = cfg.animation
    recorder = AnimationRecorder(anim.frames, anim.every, predictor.spec.history + 1) if anim.path or anim.still else None
    log.info("replaying %s frames %d..%s (%s)", recording.source_id, cfg.start, stop or recording.num_steps,
             "real time" if cfg.realtime else "as fast as possible")  # fmt: skip
    stats = replay(predictor, recording, cfg.start, stop, cfg.realtime,
                   on_step=recorder.on_step if recorder is not None else None)  # fmt: skip
    summary = {
        "recording": recording.source_id, "checkpoint": str(cfg.ckpt_path), "head": system.head_name,
        "dataset": data["name"], "dt": recording.dt, "realtime": cfg.realtime, "threads": torch.get_num_threads(),
        "runtime": cfg.runtime, "targets": cfg.targets, **stats.summary(), "state_after": predictor.state_size(),
    }  # fmt: skip
    if recorder is not None and recorder.snapshots:
        files = render(recorder.snapshots, recording.lanes, recording.dt, anim.path, anim.fps, anim.dpi, anim.focus,
                       anim.radius, anim.still, anim.still_frame)  # fmt: skip
        summary["animation"] = [str(f) for f in files]
    write_summary(Path(cfg.paths.output_dir) / "stream.json", summary)
    print(f"run directory: {cfg.paths.output_dir}")
    return summary


main = checkpoint_command("stream", run)


if __name__ == "__main__":
    main()
