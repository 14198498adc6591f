"""Which INTERACTION recordings there are and which split each belongs to (by recording, never by window)."""

from __future__ import annotations

import fnmatch
import logging
import zlib
from dataclasses import dataclass
from pathlib import Path

from retrospect.data.sources.splits import holdout_indices
from retrospect.errors import DataSourceError, NoScenariosError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RecordingFile:
    """One recording: its vehicle file and (optionally) the pedestrian file with the same index."""

    location: str
    vehicles: Path
    pedestrians: Path | None = None

    @property
    def stem(self) -> str:  # "vehicle_tracks_000"
        return self.vehicles.name.split(".")[0]

    @property
    def name(self) -> str:
        return f"{self.location}/{self.stem}"


def discover_recordings(root: Path, locations: list[str] | None, files: list[str] | None,
                        include_pedestrians: bool) -> list[RecordingFile]:  # fmt: skip
    """The recordings under ``root`` (``<location>/vehicle_tracks_XXX.csv[.gz]``), by location and file, limited
    to ``locations`` (folder names) and ``files`` (glob patterns on ``<location>/<file name>``) where given."""
    locs = sorted(p.name for p in root.iterdir() if p.is_dir())
    if locations is not None:
        unknown = sorted(set(locations) - set(locs))
        if unknown:
            raise DataSourceError(
                f"data.source.locations names {unknown}, which are not folders of {root} (available: {locs})"
            )
        locs = [loc for loc in locs if loc in set(locations)]
    recordings = []
    for loc in locs:
        found = by_stem(root / loc, "vehicle_tracks_")
        peds = by_stem(root / loc, "pedestrian_tracks_")
        for stem, path in sorted(found.items()):
            ped = peds.get(stem.replace("vehicle", "pedestrian")) if include_pedestrians else None
            recordings.append(RecordingFile(loc, path, ped))
    if files is not None:
        rel = [f"{r.location}/{r.vehicles.name}" for r in recordings]
        keep: set[int] = set()
        for pattern in files:
            hits = {i for i, name in enumerate(rel) if fnmatch.fnmatchcase(name, pattern)}
            if not hits:
                raise DataSourceError(
                    f"data.source.files pattern {pattern!r} matches no vehicle track file under {root} "
                    f"(patterns match '<location>/<file name>', e.g. 'DR_USA_Intersection_EP0/vehicle_tracks_000.csv.gz')"
                )
            keep |= hits
        recordings = [r for i, r in enumerate(recordings) if i in keep]
    if not recordings:
        raise NoScenariosError(f"no INTERACTION vehicle track files (<location>/vehicle_tracks_*.csv[.gz]) under {root}")
    return recordings


def by_stem(folder: Path, prefix: str) -> dict[str, Path]:
    """``{stem: path}`` of ``<prefix>*.csv`` / ``.csv.gz``; the uncompressed copy wins where both exist."""
    out: dict[str, Path] = {}
    for path in sorted(folder.glob(f"{prefix}*.csv.gz")) + sorted(folder.glob(f"{prefix}*.csv")):
        stem = path.name.split(".")[0]
        if stem in out:
            log.warning("%s and %s hold the same recording; using the uncompressed %s", out[stem], path, path.name)
        out[stem] = path
    return out


def assign_splits(recordings: list[RecordingFile], val_list: Path | None, val_fraction: float, split_seed: int,
                  limit_files: int | None) -> dict[str, list[RecordingFile]]:  # fmt: skip
    """Deterministic train/val assignment by recording: the official ``val_list``, else per location a seeded
    ``val_fraction``; then the first ``limit_files`` of each split."""
    by_loc: dict[str, list[RecordingFile]] = {}
    for r in recordings:
        by_loc.setdefault(r.location, []).append(r)
    val: set[str] = set()
    if val_list is not None:
        val = set(read_val_list(val_list))
    else:
        for loc, recs in sorted(by_loc.items()):
            # Both splits see every location that has 2+ recordings. Seed per location from a stable hash
            # (not Python's salted hash()), so adding a location does not reshuffle the others.
            held = holdout_indices(len(recs), val_fraction, [split_seed, zlib.crc32(loc.encode())])
            val |= {recs[i].name for i in held}
    out = {
        "train": [r for r in recordings if r.name not in val],
        "val": [r for r in recordings if r.name in val],
    }
    if limit_files is not None:
        out = {k: v[:limit_files] for k, v in out.items()}
    for split, recs in out.items():
        log.info("INTERACTION %s: %d recordings (%s)", split, len(recs), ", ".join(sorted({r.location for r in recs})))
    return out


def read_val_list(path: Path) -> list[str]:
    """Parse the official list: a location line, then its ``vehicle_tracks_XXX`` lines; blank lines separate."""
    if not path.is_file():
        raise DataSourceError(
            f"data.source.val_list {path} does not exist; point it at the validation-set list or set it to null"
        )
    names, loc = [], None
    for lineno, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.strip()
        if not line:
            loc = None
        elif line.startswith("vehicle_tracks_"):
            if loc is None:
                raise DataSourceError(f"{path}: line {lineno}: {line!r} appears before any location line")
            names.append(f"{loc}/{line.split('.')[0]}")
        else:
            loc = line
    return names
