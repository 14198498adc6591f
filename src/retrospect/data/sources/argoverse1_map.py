"""Argoverse 1 HD vector maps: lane centerlines and their attributes per city, read from the released XML.

The maps (``hd_maps.tar.gz`` -> ``map_files/``) hold one ``pruned_argoverse_<CITY>_<ID>_vector_map.xml`` per city
(MIA_10316, PIT_10314) in Argoverse's modified OSM form::

    <ArgoverseVectorMap>
      <node id="0" x="3168.07" y="1674.66" />            (optional height="...")
      <way lane_id="9604854">
        <tag k="has_traffic_control" v="False" />       True | False
        <tag k="turn_direction" v="NONE" />             NONE | LEFT | RIGHT
        <tag k="is_intersection" v="False" />
        <tag k="l_neighbor_id" v="None" />              lane id | None
        <tag k="r_neighbor_id" v="None" />
        <nd ref="0" /> ... <nd ref="9" />               centerline, in order
        <tag k="predecessor" v="9608794" />             0..n times
        <tag k="successor" v="9609147" />               0..n times
      </way>
    </ArgoverseVectorMap>

Only the XML is needed for centerlines; the ``*_tableidx_to_laneid_map.json`` and ``*.npy`` rasters that come
with it serve argoverse-api's spatial index and rasters and are not read here (lanes are indexed by bounding box).
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retrospect.data.scenario import LANE_ATTRIBUTES, LaneMap
from retrospect.errors import DataSourceError

log = logging.getLogger(__name__)

#: City code (as in the forecasting CSVs' CITY_NAME) -> map id in the released file names.
CITY_IDS = {"MIA": 10316, "PIT": 10314}
#: Way tags defined once per lane; predecessor and successor may repeat.
UNIQUE_TAGS = ("has_traffic_control", "turn_direction", "is_intersection", "l_neighbor_id", "r_neighbor_id")
TURN_CODES = {"NONE": 0, "LEFT": 1, "RIGHT": -1}


class ArgoverseMapError(DataSourceError):
    """An Argoverse 1 vector map is missing or malformed."""


class MissingCityMapError(ArgoverseMapError):
    """No vector map XML for a city in the map folder."""


def map_file_name(city: str) -> str:
    if city not in CITY_IDS:
        raise MissingCityMapError(f"unknown Argoverse 1 city {city!r}; known: {sorted(CITY_IDS)}")
    return f"pruned_argoverse_{city}_{CITY_IDS[city]}_vector_map.xml"


@dataclass(frozen=True)
class CityLaneMap:
    """All lane segments of one city. N lanes; lane ids are Argoverse's integer ``lane_id``.

    centerlines: N arrays (n_i, 2) float64 city metres; has_traffic_control, is_intersection (N,) bool;
    turn_direction (N,) int8 (-1 right, 0 none, 1 left); l_neighbor, r_neighbor (N,) int64 lane id, -1 = none;
    predecessors, successors: N tuples of lane ids; bbox (N, 4) float64 (min x, min y, max x, max y).
    """

    city: str
    lane_ids: np.ndarray
    centerlines: list[np.ndarray]
    has_traffic_control: np.ndarray
    turn_direction: np.ndarray
    is_intersection: np.ndarray
    l_neighbor: np.ndarray
    r_neighbor: np.ndarray
    predecessors: list[tuple[int, ...]]
    successors: list[tuple[int, ...]]
    bbox: np.ndarray

    def __len__(self) -> int:
        return len(self.centerlines)

    def index_of(self, lane_id: int) -> int:
        hit = np.flatnonzero(self.lane_ids == lane_id)
        if not len(hit):
            raise KeyError(f"lane {lane_id} is not in the {self.city} map")
        return int(hit[0])

    def lanes_in_bbox(self, xmin: float, ymin: float, xmax: float, ymax: float) -> np.ndarray:
        """Indices of lanes whose bounding box overlaps the query box, in map order."""
        b = self.bbox
        return np.flatnonzero((b[:, 0] <= xmax) & (b[:, 2] >= xmin) & (b[:, 1] <= ymax) & (b[:, 3] >= ymin))

    def lane_map(self, indices: np.ndarray | None = None) -> LaneMap:
        """These lanes (all when None) as a ``LaneMap``; speed limits are not in the AV1 maps (0 = unknown)."""
        idx = np.arange(len(self)) if indices is None else np.asarray(indices, np.int64)
        attrs = np.zeros((len(idx), len(LANE_ATTRIBUTES)), np.float32)
        attrs[:, LANE_ATTRIBUTES.index("is_intersection")] = self.is_intersection[idx]
        attrs[:, LANE_ATTRIBUTES.index("turn_direction")] = self.turn_direction[idx]
        return LaneMap([self.centerlines[i] for i in idx], attrs, [str(self.lane_ids[i]) for i in idx])

    def crop(self, points: np.ndarray, radius: float) -> LaneMap:
        """Lanes that may come within ``radius`` of ``points`` (P, 2): box overlap, a superset of the exact set."""
        lo, hi = points.min(0) - radius, points.max(0) + radius
        return self.lane_map(self.lanes_in_bbox(lo[0], lo[1], hi[0], hi[1]))


def _bool(value: str, path: Path, lane: str, key: str) -> bool:
    if value == "True":
        return True
    if value == "False":
        return False
    raise ArgoverseMapError(f"{path}: lane {lane}: tag {key!r} is {value!r}, expected 'True' or 'False'")


def _neighbor(value: str, path: Path, lane: str, key: str) -> int:
    if value == "None":
        return -1
    try:
        return int(value)
    except ValueError:
        raise ArgoverseMapError(
            f"{path}: lane {lane}: tag {key!r} is {value!r}, expected a lane id or 'None'"
        ) from None


def load_vector_map(path: str | Path, city: str | None = None) -> CityLaneMap:
    """Parse one vector map XML (streamed: the city files hold ~10^5 lanes and ~10^6 nodes)."""
    path = Path(path)
    if not path.is_file():
        raise MissingCityMapError(f"vector map {path} does not exist")
    city = city or path.name.replace("pruned_argoverse_", "").split("_")[0]
    nodes: dict[int, tuple[float, float]] = {}
    lanes: list[dict] = []
    try:
        depth, root = 0, None
        for event, elem in ET.iterparse(str(path), events=("start", "end")):
            if event == "start":
                depth += 1
                root = elem if root is None else root
                continue
            depth -= 1
            if depth != 1:  # the root itself, or <tag>/<nd> children handled with their <way>
                continue
            if elem.tag == "node":
                try:
                    nodes[int(elem.attrib["id"])] = (float(elem.attrib["x"]), float(elem.attrib["y"]))
                except (KeyError, ValueError) as e:
                    raise ArgoverseMapError(
                        f"{path}: node {dict(elem.attrib)} lacks a valid id, x or y ({e})"
                    ) from None
            elif elem.tag == "way":
                lanes.append(_parse_way(elem, nodes, path))
            else:
                raise ArgoverseMapError(
                    f"{path}: unexpected element <{elem.tag}> (expected <node> and <way> only)"
                )
            root.clear()  # processed children are not kept: memory stays flat on the city-sized files
    except ET.ParseError as e:
        raise ArgoverseMapError(
            f"{path}: not well-formed XML ({e}); re-extract the map from hd_maps.tar.gz"
        ) from e
    if not lanes:
        raise ArgoverseMapError(f"{path}: no <way> (lane) elements; is this an Argoverse 1 vector map?")
    lines = [ln["centerline"] for ln in lanes]
    bbox = np.array([[*ln.min(0), *ln.max(0)] for ln in lines], np.float64)
    log.info("%s: %d lanes, %d nodes", path.name, len(lanes), len(nodes))
    return CityLaneMap(
        city=city,
        lane_ids=np.array([ln["lane_id"] for ln in lanes], np.int64),
        centerlines=lines,
        has_traffic_control=np.array([ln["has_traffic_control"] for ln in lanes], bool),
        turn_direction=np.array([ln["turn_direction"] for ln in lanes], np.int8),
        is_intersection=np.array([ln["is_intersection"] for ln in lanes], bool),
        l_neighbor=np.array([ln["l_neighbor_id"] for ln in lanes], np.int64),
        r_neighbor=np.array([ln["r_neighbor_id"] for ln in lanes], np.int64),
        predecessors=[tuple(ln["predecessor"]) for ln in lanes],
        successors=[tuple(ln["successor"]) for ln in lanes],
        bbox=bbox,
    )


def _parse_way(elem: ET.Element, nodes: dict[int, tuple[float, float]], path: Path) -> dict:
    lane = elem.attrib.get("lane_id")
    if lane is None:
        raise ArgoverseMapError(f"{path}: a <way> has no lane_id attribute")
    try:
        lane_id = int(lane)
    except ValueError:
        raise ArgoverseMapError(f"{path}: <way lane_id={lane!r}> is not an integer lane id") from None
    tags: dict[str, str] = {}
    out: dict = {"lane_id": lane_id, "predecessor": [], "successor": []}
    refs: list[int] = []
    for child in elem:
        if child.tag == "nd":
            try:
                refs.append(int(child.attrib["ref"]))
            except (KeyError, ValueError):
                raise ArgoverseMapError(f"{path}: lane {lane}: <nd> without an integer ref") from None
        elif child.tag == "tag":
            k, v = child.attrib.get("k"), child.attrib.get("v")
            if k in ("predecessor", "successor"):
                out[k].append(_neighbor(v, path, lane, k))
            elif k is not None:
                tags[k] = v
    missing = [k for k in UNIQUE_TAGS if k not in tags]
    if missing:
        raise ArgoverseMapError(f"{path}: lane {lane} lacks tag(s) {missing}")
    unknown_refs = [r for r in refs if r not in nodes]
    if unknown_refs:
        raise ArgoverseMapError(
            f"{path}: lane {lane} refers to undefined node(s) {unknown_refs[:5]} (nodes precede ways)"
        )
    if len(refs) < 2:
        raise ArgoverseMapError(f"{path}: lane {lane} has {len(refs)} centerline node(s), needs at least 2")
    turn = tags["turn_direction"]
    if turn not in TURN_CODES:
        raise ArgoverseMapError(
            f"{path}: lane {lane}: turn_direction {turn!r} is not one of {sorted(TURN_CODES)}"
        )
    out["centerline"] = np.array([nodes[r] for r in refs], np.float64)
    out["has_traffic_control"] = _bool(tags["has_traffic_control"], path, lane, "has_traffic_control")
    out["is_intersection"] = _bool(tags["is_intersection"], path, lane, "is_intersection")
    out["turn_direction"] = TURN_CODES[turn]
    out["l_neighbor_id"] = _neighbor(tags["l_neighbor_id"], path, lane, "l_neighbor_id")
    out["r_neighbor_id"] = _neighbor(tags["r_neighbor_id"], path, lane, "r_neighbor_id")
    return out


def city_map_path(map_dir: str | Path, city: str) -> Path:
    """Where the vector map of ``city`` must be; a named error listing what the folder holds otherwise."""
    map_dir = Path(map_dir)
    path = map_dir / map_file_name(city)
    if not path.is_file():
        have = sorted(p.name for p in map_dir.glob("*.xml")) if map_dir.is_dir() else []
        raise MissingCityMapError(
            f"no Argoverse 1 vector map for {city}: expected {path} (folder holds {have or 'no XML files'}); "
            "extract map_files/ of hd_maps.tar.gz there, or set data.source.map_dir=null to run without lanes"
        )
    return path
