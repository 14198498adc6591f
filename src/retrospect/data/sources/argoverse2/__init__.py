"""Argoverse 2 -> rollout samples, through the official ``av2`` package (extra ``av2``).

Two formats (``format``):

``forecasting`` (motion forecasting data set): one folder per scenario with ``scenario_<id>.parquet`` (read with
    ``av2.datasets.motion_forecasting.scenario_serialization.load_argoverse_scenario_parquet``) and
    ``log_map_archive_<id>.json`` (``av2.map.map_api.ArgoverseStaticMap.from_json``). A scenario is 11 s: 110 steps
    at 10 Hz (50 observed + 60 future). The focal track (category 3) is the target (``targets: scored`` adds the
    scored tracks). Default profile (conf/data/argoverse2.yaml): T_h = 20 (2 s, as the paper on Argoverse),
    T_f = 60 (AV2's official 6 s horizon), R = 6, stride 5 (0.5 s, as on nuScenes): window
    20 + 5 * 5 + 1 + 60 = 106 <= 110 steps. (T_h 20, T_f 60, R 4, stride 10 would need 111 > 110.) Velocities
    are the file's ``velocity_x/y``, passed through: they are the data set's tracker estimates, and AV2 does not
    document whether they use later frames (on the shared scenario they match no finite difference of the
    positions: backward, central and forward all differ by a median 0.27 m/s).

``sensor`` (sensor data set logs): ``annotations.feather`` (or ``annotations_with_ego.feather``) with 3D cuboids in
    the ego frame of each sweep, composed with ``city_SE3_egovehicle.feather`` (``av2.utils.io.read_city_SE3_ego``) at
    the same timestamp into city coordinates; vector map ``map/log_map_archive_*.json``. Logs are continuous (~15.5 s
    at 10 Hz), so rollouts are cut with ``cut_rollouts`` for every vehicle tracked long enough (``targets``), windows
    every ``hop`` steps. Velocities are causal backward differences over the sweep timestamps (to the track's previous
    annotation, up to 1.5 s back; 0 at its first one: ``kinematics.causal_velocity``). The ego is added from the pose
    table when the annotations do not contain an ``EGO_VEHICLE`` track (``include_ego``).

Lanes: every lane segment's centerline from ``ArgoverseStaticMap.get_lane_segment_centerline`` (left/right boundaries
averaged, as the API does), ``is_intersection`` from the map, turn direction from the centerline's heading change.
Splits: the official layout is one folder per split (``split_dirs``); ``split_lists`` can pick scenarios/logs by id
(e.g. the four shared sensor logs). The profile's ``dt`` may be a whole multiple of 0.1 s (every k-th step, from
``phase``).

Files: ``source.py`` (options, splits, maps, cache key: what both formats share), ``forecasting.py``
(``ForecastingSource``), ``sensor.py`` (``SensorLogSource``), ``api.py`` (the av2 imports).
"""


# the formats register themselves with Argoverse2Source (forecasting first: the order messages list them in)
from retrospect.data.sources.argoverse2.forecasting import FORECASTING_TYPES, ForecastingSource
from retrospect.data.sources.argoverse2.sensor import SENSOR_TYPES, SensorLogSource
from retrospect.data.sources.argoverse2.source import CONFIG, Argoverse2Source, Argoverse2SourceConfig

__all__ = ["CONFIG", "FORECASTING_TYPES", "SENSOR_TYPES", "Argoverse2Source", "Argoverse2SourceConfig",
           "ForecastingSource", "SensorLogSource"]
