"""INTERACTION v1.0 drone recordings ("DR_" locations) -> closed-loop rollout samples.

Layout (as in the official release's ``recorded_trackfiles/`` and ``maps/``)::

    <root>/<location>/vehicle_tracks_XXX.csv[.gz]      one continuous recording (~300 s, 10 Hz)
    <root>/<location>/pedestrian_tracks_XXX.csv[.gz]   optional, same recording (no heading or size)
    <map_dir>/<location>.osm                           Lanelet2 map in lat/lon

Every recording becomes one ``Recording`` (frame_id -> time index) with the lanelet centerlines of its location;
every vehicle tracked for a whole window yields rollouts (``cut_rollouts`` with a configurable hop). Train and
validation are split by recording file, so windows of one recording never land in both splits.

Files: ``source.py`` (options, the adapter), ``recordings.py`` (which recordings, which split), ``tracks.py`` (track
files -> arrays, row checks), ``maps.py`` (each location's map, checked against each recording), ``lanelet.py``
(Lanelet2 centerlines), ``errors.py``.
"""

from retrospect.data.sources.interaction.errors import (
    BadTrackError,
    InteractionDataError,
    Lanelet2MissingError,
    MapLoadError,
    MissingMapError,
    UnknownAgentTypeError,
)
from retrospect.data.sources.interaction.lanelet import load_lanelet_lanes, parse_speed
from retrospect.data.sources.interaction.recordings import RecordingFile
from retrospect.data.sources.interaction.source import CONFIG, InteractionSource, InteractionSourceConfig

__all__ = [
    "CONFIG", "BadTrackError", "InteractionDataError", "InteractionSource", "InteractionSourceConfig",
    "Lanelet2MissingError", "MapLoadError", "MissingMapError", "RecordingFile", "UnknownAgentTypeError",
    "load_lanelet_lanes", "parse_speed",
]
