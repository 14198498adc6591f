"""Schema of ``conf/stream.yaml``, the root config of ``python -m retrospect.stream`` (registered by
``retrospect.config.schema.register_configs`` as ``schema/stream_root``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING

from retrospect.config.schema import PathsConfig, ranged


@dataclass
class StreamAnimationConfig:
    path: Optional[str] = None  # a .gif file (PillowWriter), or else a folder of PNGs; None: no animation
    still: Optional[str] = None  # also one frame as PNG
    still_frame: Optional[int] = ranged(None, ge=0)  # which (None: the middle one where the focus's buffer is fullest)
    frames: int = ranged(100, ge=1)  # draw at most this many frames, from the first replayed one
    every: int = ranged(1, ge=1)  # draw every n-th frame
    fps: int = ranged(10, ge=1)
    dpi: int = ranged(80, ge=10)
    focus: Optional[str] = None  # follow this agent id (None: the whole scene)
    radius: float = ranged(40.0, gt=0)  # m shown around the focus


@dataclass
class StreamRootConfig:
    """Root of ``stream.yaml``."""

    task_name: str = "stream"
    seed: int = 0
    ckpt_path: str = MISSING
    split: str = ranged("val", choices=("train", "val"))
    recording: int = ranged(0, ge=0)  # which recording of the split, in the source's order
    start: int = ranged(0, ge=0)  # first frame replayed
    max_frames: Optional[int] = ranged(None, ge=1)  # None: to the recording's end
    realtime: bool = False  # pace the frames data.dt apart (else as fast as possible)
    targets: str = ranged("moving_vehicles", choices=("moving_vehicles", "ids"))
    target_ids: list = field(default_factory=list)  # targets=ids: these agent ids
    min_speed: float = ranged(1.0, ge=0)  # targets=moving_vehicles: m/s a vehicle must reach once
    threads: int = ranged(2, ge=1)  # torch intra-op threads
    # eager modules, or the predictor and head as frozen TorchScript traces (streaming/runtime.py: faster per step)
    runtime: str = ranged("eager", choices=("eager", "torchscript"))
    use_training_data_config: bool = True  # the checkpoint's data config, command-line data.* on top
    animation: StreamAnimationConfig = field(default_factory=StreamAnimationConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    data: Any = MISSING
