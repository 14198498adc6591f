"""The Lanelet2 map of each INTERACTION location, loaded once and checked to be the map of each recording."""

from __future__ import annotations

import logging
from pathlib import Path

from retrospect.data.rollout import DiscardCounter
from retrospect.data.scenario import AgentType, LaneMap, Recording
from retrospect.data.sources.interaction.errors import MissingMapError
from retrospect.data.sources.interaction.lanelet import load_lanelet_lanes
from retrospect.data.sources.interaction.recordings import RecordingFile
from retrospect.data.sources.lane_maps import lane_coverage
from retrospect.errors import MapMismatchError

log = logging.getLogger(__name__)

#: A location's map must have a lane within ~5 m of at least this share of a recording's vehicle positions (its own
#: map: >= 95 % on every shared recording; a map of a far-away location: ~0 %; maps that overlap in coordinates can
#: reach 90 %, and then their lanes are where the vehicles drive anyway).
MIN_MAP_COVERAGE = 0.5


class LocationMaps:
    """``<map_dir>/<location>.osm`` per location; ``require_map=False`` runs a location without (or with a wrong)
    map without lanes, counted as ``map_missing`` / ``map_mismatch``."""

    def __init__(self, map_dir: Path, require_map: bool) -> None:
        self.map_dir, self.require_map = map_dir, require_map
        self._lanes: dict[str, LaneMap | None] = {}

    def path(self, location: str) -> Path:
        return self.map_dir / f"{location}.osm"

    def location_lanes(self, location: str, discards: DiscardCounter) -> LaneMap | None:
        """The lanes of a location's map; None when it has none and ``require_map=false`` (counted)."""
        if location in self._lanes:
            return self._lanes[location]
        path = self.path(location)
        if not path.is_file():
            if self.require_map:
                raise MissingMapError(
                    f"no Lanelet2 map for location {location!r}: expected {path}; put the release's maps/ folder "
                    "there (data.source.map_dir), or set data.source.require_map=false to run without lanes"
                )
            discards["map_missing"] += 1  # counted per location, once per source instance
            log.warning("no map %s: location %s runs without lanes (require_map=false)", path, location)
            lanes = None
        else:
            lanes = load_lanelet_lanes(path)
        self._lanes[location] = lanes
        return lanes

    def recording_lanes(self, rec: RecordingFile, recording: Recording, discards: DiscardCounter) -> LaneMap:
        """The location's lanes, checked to be the map of this recording (lanes where its vehicles drive)."""
        lanes = self.location_lanes(rec.location, discards)
        if lanes is None:
            return LaneMap.empty()
        path = self.path(rec.location)
        vehicles = recording.types == int(AgentType.VEHICLE)
        points = recording.positions[vehicles][recording.valid[vehicles]][::10]
        coverage = lane_coverage(lanes, points)
        if coverage >= MIN_MAP_COVERAGE:
            return lanes
        what = (
            f"{path}: {len(lanes)} lanes, but only {coverage:.0%} of the vehicle positions of {rec.vehicles} lie "
            f"near one (at least {MIN_MAP_COVERAGE:.0%} expected)"
            if len(lanes)
            else f"{path}: no drivable lanelet: this is not a Lanelet2 map (or an empty one)"
        )
        if self.require_map:
            raise MapMismatchError(
                f"{what}; it is not the map of location {rec.location!r}: put that location's map there, or set "
                "data.source.require_map=false to run the recording without lanes (counted as map_mismatch)"
            )
        discards["map_mismatch"] += 1
        log.warning("%s; recording %s runs without lanes (require_map=false)", what, rec.name)
        return LaneMap.empty()
