"""The parts of the official ``av2`` package the Argoverse 2 source uses, imported on first use (extra ``av2``)."""

from __future__ import annotations

from typing import Any

from retrospect.errors import MissingExtraError


def import_av2() -> dict[str, Any]:
    try:
        from av2.datasets.motion_forecasting import scenario_serialization
        from av2.datasets.motion_forecasting.data_schema import ArgoverseScenario, TrackCategory
        from av2.geometry.geometry import quat_to_mat
        from av2.map.map_api import ArgoverseStaticMap
        from av2.utils.io import read_city_SE3_ego, read_feather
    except ImportError as e:
        raise MissingExtraError(
            f"the Argoverse 2 source needs the av2 package ({e}); install it with: pip install retrospect[av2]"
        ) from e
    return {
        "load_parquet": scenario_serialization.load_argoverse_scenario_parquet,
        "tracks_from_frame": scenario_serialization._load_tracks_from_tabular_format,
        "ArgoverseScenario": ArgoverseScenario,
        "TrackCategory": TrackCategory,
        "ArgoverseStaticMap": ArgoverseStaticMap,
        "quat_to_mat": quat_to_mat,
        "read_city_SE3_ego": read_city_SE3_ego,
        "read_feather": read_feather,
    }
