"""The INTERACTION source: its options (``InteractionSourceConfig``) and the adapter behind the shared loop."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import MISSING

from retrospect.data.rollout import DiscardCounter, RolloutSpec
from retrospect.data.scenario import Recording
from retrospect.data.sources.base import RecordingSource, SourceConfig, targets_by_type
from retrospect.data.sources.files import content_signature, existing_folder
from retrospect.data.sources.interaction.maps import LocationMaps
from retrospect.data.sources.interaction.recordings import RecordingFile, assign_splits, discover_recordings
from retrospect.data.sources.interaction.tracks import TrackReader
from retrospect.errors import DataSourceError


@dataclass
class InteractionSourceConfig(SourceConfig):
    """Schema of ``data.source`` for INTERACTION (checked by Hydra at composition)."""

    _target_: str = "retrospect.data.sources.interaction.InteractionSource"
    root: str = MISSING  # folder holding <location>/vehicle_tracks_XXX.csv[.gz] (the release's recorded_trackfiles)
    map_dir: str = MISSING  # folder holding <location>.osm
    dt: float = 0.1  # seconds per timestep; a multiple of the files' frame period (10 Hz) subsamples frames
    hop: int = 10  # timesteps between the starts of consecutive windows of one target
    locations: list[str] | None = None  # only these location folders (None = all)
    files: list[str] | None = None  # glob patterns on "<location>/<file name>" (None = all vehicle files)
    limit_files: int | None = None  # per split, the first N recordings after splitting (quick runs, tests)
    val_list: str | None = None  # official "validation-set-list" file; overrides val_fraction when given
    val_fraction: float = 0.2  # per location, this share of recordings (at least 1 and at most n-1) is val
    split_seed: int = 0  # seeds the per-location assignment (independent of the training seed)
    include_pedestrians: bool = True  # add pedestrian_tracks_XXX of the same recording as context agents
    min_target_displacement: float = 0.0  # m over a window's current+future span; below: "target_stationary"
    # False: a location without map, or with a map that is not its own, runs without lanes (counted as
    # "map_missing" / "map_mismatch")
    require_map: bool = True


CONFIG = InteractionSourceConfig


class InteractionSource(RecordingSource):
    """INTERACTION recordings as closed-loop rollouts; see the package docstring and ``InteractionSourceConfig``."""

    name = "INTERACTION"
    Config = InteractionSourceConfig
    splits: tuple[str, ...] = ("train", "val")

    def __init__(self, config: InteractionSourceConfig | None = None, /, **options: Any) -> None:
        """From an ``InteractionSourceConfig`` or, as Hydra instantiates ``data.source``, from its fields."""
        cfg = self.configure(config, options)
        self.root = existing_folder(cfg.root, lambda folder: DataSourceError(
            f"INTERACTION root {folder} is not a folder; set data.source.root to the folder holding "
            "<location>/vehicle_tracks_XXX.csv[.gz] (the release's recorded_trackfiles)"
        ))
        self.map_dir = Path(cfg.map_dir).expanduser().resolve()
        if not cfg.dt > 0:
            raise DataSourceError(f"data.source.dt must be positive, got {cfg.dt}")
        if not 0.0 <= cfg.val_fraction <= 1.0:
            raise DataSourceError(f"data.source.val_fraction must lie in [0, 1], got {cfg.val_fraction}")
        self.dt = float(cfg.dt)
        self.locations = list(cfg.locations) if cfg.locations is not None else None
        self.files = list(cfg.files) if cfg.files is not None else None
        self.limit_files = cfg.limit_files
        self.val_list = Path(cfg.val_list).expanduser().resolve() if cfg.val_list else None
        self.val_fraction = float(cfg.val_fraction)
        self.split_seed = int(cfg.split_seed)
        self.include_pedestrians = cfg.include_pedestrians
        self.require_map = cfg.require_map
        self.tracks = TrackReader(self.dt, self.max_abs_coordinate, self.on_bad_input)
        self.maps = LocationMaps(self.map_dir, self.require_map)
        self._recordings = discover_recordings(self.root, self.locations, self.files, self.include_pedestrians)
        self._split_files = assign_splits(self._recordings, self.val_list, self.val_fraction, self.split_seed,
                                          self.limit_files)  # fmt: skip

    def split_recordings(self, split: str) -> list[str]:
        """Names ``<location>/vehicle_tracks_XXX`` of the recordings in ``split``."""
        self.check_split(split)
        return [r.name for r in self._split_files[split]]

    # ---------------------------------------------------------------------------------------- the contract
    def items(self, split: str) -> list[RecordingFile]:
        return self._split_files[split]

    def describe(self, item: RecordingFile) -> str:
        return str(item.vehicles)

    def load(self, item: RecordingFile, discards: DiscardCounter, spec: RolloutSpec | None) -> tuple[Recording, list[int]]:
        """One recording on the ``dt`` grid, with every vehicle as a target (``spec`` unused: whole maps)."""
        recording = self.load_recording(item, discards)
        return recording, targets_by_type(recording.types, vehicles_only=True)

    def load_recording(self, rec: RecordingFile, discards: DiscardCounter) -> Recording:
        """One recording on the ``dt`` grid with its location's lanes (not yet checked for plausibility)."""
        recording = self.tracks.recording(rec, discards)
        lanes = self.maps.recording_lanes(rec, recording, discards)
        return Recording(**{**recording.__dict__, "lanes": lanes})

    # ---------------------------------------------------------------------------------------- cache key
    def fingerprint(self) -> dict:
        # by content, not modification time: the release is ~1 GB, and a copy of it (a new machine) keeps its cache
        def stat(p: Path | None) -> dict | None:
            return None if p is None else content_signature(p)

        maps = sorted({r.location for r in self._recordings})
        return {
            "source": "interaction",
            "splits": {split: [r.name for r in recs] for split, recs in self._split_files.items()},
            "files": [[stat(r.vehicles), stat(r.pedestrians)] for r in self._recordings],
            "maps": [stat(self.maps.path(m)) if self.maps.path(m).is_file() else None for m in maps],
            "val_list": stat(self.val_list) if self.val_list is not None else None,
            "settings": {
                "dt": self.dt, "val_fraction": self.val_fraction, "split_seed": self.split_seed,
                "include_pedestrians": self.include_pedestrians, "require_map": self.require_map,
                "limit_files": self.limit_files, **self.shared_settings(),
            },
        }  # fmt: skip
