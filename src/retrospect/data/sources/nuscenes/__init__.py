"""nuScenes prediction challenge -> closed-loop rollout samples, through the official devkit (extra ``nuscenes``).

Samples follow the paper's preprocessing: 2 Hz keyframes, T_h = 4, T_f = 12, R = 7 consecutive samples of the same
target, stride 1 sample (0.5 s). The challenge split (``get_prediction_challenge_split``: train, train_val, val,
mini_train, mini_val) lists ``"<instance>_<sample>"`` tokens; each token becomes one rollout in which the token's
sample is the current time of the **last** rollout step (``token_step: last``; ``first`` is also offered). With the
last step anchored, the split's token set defines exactly the evaluation points of the final step, and every
rollout step r = 1..R lies R - r samples before it.

A token is kept only if the target is annotated at every sample from the first step's current time through the last
step's final future point (checked with ``PredictHelper.get_past_for_agent``/``get_future_for_agent``, i.e. the
devkit's own time-buffered iteration). Otherwise it is counted as one of

    token_too_close_to_scene_start / token_too_close_to_scene_end   the scene lacks the samples the rollout needs
    target_not_tracked_for_rollout                                  the target has a gap in them
    sample_gap                                                      consecutive samples more than max_sample_gap apart

plus ``build_rollout``'s own reasons. The scenario over the whole window is built from the annotations: position
from ``translation``, heading = yaw of the ``rotation`` quaternion, velocity = backward difference of the
translations to the instance's previous annotation over the sample timestamps (``kinematics.causal_velocity``; 0 at
an instance's first annotation and after a gap of more than 1.5 s, the devkit's own limit, counted as
``velocity_unavailable``). The devkit's ``NuScenes.box_velocity`` is not used: it is the centred difference between
the previous and the *next* annotation, 0.5 s in the future, so a history's last velocity would contain the first
future position. Size from ``size`` (w, l, h), type from ``category_name`` (vehicle.bicycle/motorcycle -> CYCLIST,
other vehicle.* -> VEHICLE, human.* -> PEDESTRIAN, animal -> OTHER; movable_object.* / static_object.* are not agents
unless ``static_objects``).

Lanes come from the map expansion (``NuScenesMap``): every lane and lane connector of a location is discretised once
with ``discretize_lanes`` (``lane_resolution`` metres), then for each rollout the lanes within
``lane_radius + one segment`` of the target's current positions are kept, like ``get_lanes_in_radius`` but without
re-querying shapely per sample. Lane connectors are flagged ``is_intersection``; the turn direction is derived
from the centerline's heading change.

Files are checked before the devkit is constructed, so a wrong ``dataroot``/``version`` gives our message naming
the missing file (tables in ``<dataroot>/<version>/``, ``maps/prediction/prediction_scenes.json``,
``maps/expansion/<location>.json``, the semantic-prior PNGs of the ``map`` table).

Files: ``source.py`` (options, file checks, tokens, one rollout per token, lanes), ``scenes.py`` (a scene's agents
as arrays), ``devkit.py`` (the devkit import).
"""

from __future__ import annotations

from retrospect.data.sources.nuscenes.devkit import devkit_import, import_devkit
from retrospect.data.sources.nuscenes.scenes import category_type, quaternion_yaw
from retrospect.data.sources.nuscenes.source import (
    CONFIG,
    NuScenesFileMissingError,
    NuScenesSource,
    NuScenesSourceConfig,
)

__all__ = ["CONFIG", "NuScenesFileMissingError", "NuScenesSource", "NuScenesSourceConfig", "category_type",
           "devkit_import", "import_devkit", "quaternion_yaw"]
