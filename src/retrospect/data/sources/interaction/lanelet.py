"""Lane centerlines of an INTERACTION location's Lanelet2 map (lanelet2, extra ``interaction``)."""

from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np

from retrospect.data.scenario import LaneMap
from retrospect.data.sources.interaction.errors import Lanelet2MissingError, MapLoadError
from retrospect.data.sources.lane_maps import lanes_from_lists

log = logging.getLogger(__name__)

#: Lanelet subtypes that are not driven on (Lanelet2 tagging spec); their centerlines are not lanes.
NON_DRIVABLE_SUBTYPES = {"crosswalk", "walkway", "stairs", "exit", "emergency_lane"}

_SPEED = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*(mph|kmh|km/h|kph|mps|m/s)?\s*$", re.IGNORECASE)
_SPEED_UNITS = {
    "mph": 0.44704,
    "kmh": 1 / 3.6,
    "km/h": 1 / 3.6,
    "kph": 1 / 3.6,
    "mps": 1.0,
    "m/s": 1.0,
    None: 1 / 3.6,
}



def parse_speed(text: str | None) -> float:
    """A Lanelet2 speed string ("15mph", "80kmh", "50") in m/s; 0 when absent or unparseable (= unknown)."""
    if not text:
        return 0.0
    m = _SPEED.match(str(text))
    if not m:
        return 0.0
    unit = m.group(2).lower() if m.group(2) else None
    return float(m.group(1)) * _SPEED_UNITS[unit]


def _truthy(value: str | None) -> bool:
    return str(value).strip().lower() in {"yes", "true", "1"}


def load_lanelet_lanes(path: Path) -> LaneMap:
    """Lane centerlines of a Lanelet2 map, projected like the INTERACTION devkit (UTM projector at lat=lon=0).

    Attributes: is_intersection from a lanelet tag where the map has one (INTERACTION maps have none: 0);
    speed_limit from the lanelet's ``speed_limit`` regulatory element (``sign_type`` like "15mph") or a
    ``speed_limit`` tag, else 0; turn_direction from a ``turn_direction`` tag (left 1, right -1), else 0.
    """
    try:
        import lanelet2
        from lanelet2.projection import UtmProjector
    except ImportError as e:  # optional dependency (extra "interaction")
        raise Lanelet2MissingError(
            f"reading {path} needs the lanelet2 package: pip install lanelet2 (or pip install retrospect[interaction])"
        ) from e
    try:
        lmap = lanelet2.io.load(str(path), UtmProjector(lanelet2.io.Origin(0.0, 0.0)))
    except RuntimeError as e:
        raise MapLoadError(
            f"{path}: lanelet2 could not load the map ({e}); re-extract it from the release"
        ) from e
    turn_codes = {"left": 1.0, "right": -1.0, "straight": 0.0}
    lines, attrs, ids = [], [], []
    skipped = 0
    for ll in sorted(lmap.laneletLayer, key=lambda item: item.id):
        tags = dict(ll.attributes)
        if tags.get("subtype") in NON_DRIVABLE_SUBTYPES:
            continue
        line = np.array([[p.x, p.y] for p in ll.centerline], np.float64)
        if len(line) < 2 or not np.isfinite(line).all():
            skipped += 1
            continue
        speed = parse_speed(tags.get("speed_limit"))
        for reg in ll.regulatoryElements:
            reg_tags = dict(reg.attributes)
            if reg_tags.get("subtype") == "speed_limit" and not speed:
                speed = parse_speed(reg_tags.get("sign_type") or reg_tags.get("speed_limit"))
        lines.append(line)
        attrs.append([
            float(_truthy(tags.get("is_intersection", tags.get("intersection")))),
            speed,
            turn_codes.get(str(tags.get("turn_direction", "")).lower(), 0.0),
        ])  # fmt: skip
        ids.append(str(ll.id))
    if skipped:
        log.warning(
            "%s: %d lanelet(s) with a degenerate centerline (< 2 finite points) are not lanes", path, skipped
        )
    lanes = lanes_from_lists(lines, attrs, ids)
    lanes.validate(str(path))
    return lanes
