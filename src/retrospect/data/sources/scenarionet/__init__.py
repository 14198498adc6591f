"""ScenarioNet pickles (nuScenes, Waymo, nuPlan, AV2 conversions) -> continuous recordings -> rollout samples.

A ScenarioNet "ScenarioDescription" is a pickled dict::

    {id, version, length,
     tracks: {track_id: {type, state: {position (T,3), heading (T,), velocity (T,2), valid (T,),
                                       length/width/height (T,) or (T,1)}, metadata: {...}}},
     map_features: {feature_id: {type, polyline (N,2|3) or list of tuples, polygon, speed_limit_kmh, ...}},
     metadata: {sdc_id, ts or timestep (T,), sample_rate, tracks_to_predict, objects_of_interest, ...},
     dynamic_map_states: {...}}

Pickles are read with a *restricted* unpickler (``pickles.py``): only numpy array reconstruction, builtin containers/scalars and
``collections`` dicts are allowed (ScenarioNet's own dict subclass is mapped to ``dict``); anything else is refused
with ``UnsafePickleError`` naming the file and the global, so a downloaded file can never run code.

The recording is resampled to the profile's ``dt`` by taking every k-th source step (nuScenes conversions are
linearly interpolated 2 Hz keyframes at 10 Hz: k = 5, ``phase`` 0 keeps exactly the original annotations).
Rollouts are cut with ``cut_rollouts`` for the chosen targets. Splits are assigned per scenario file, from explicit
lists first, then by a stable hash of the scenario id into ``split_fractions`` (deterministic, order independent).

Velocities (``velocity``): ``given`` passes ``state.velocity`` through where a track has one; ``from_positions``
always derives them. Derived velocities (also for a track without ``state.velocity``) are causal backward differences
on the source grid (``kinematics.causal_velocity``: 0 at a track's first step). A given velocity may itself use the
future: ScenarioNet's nuScenes converter writes ``velocity[k] = (position[k+1] - position[k]) / 0.1`` on its
interpolated 10 Hz grid, so at an original keyframe it is exactly the displacement to the *next* keyframe, 0.5 s
ahead (checked on the shared v1.0-mini pickles); use ``from_positions`` for nuScenes conversions. Waymo's given
velocities equal the backward difference of its positions (checked on the shared Waymo pickle); those positions
come from Waymo's offboard auto-labelling, which sees the whole run.

Files: ``source.py`` (options, splits, one pickle -> Recording and targets), ``description.py`` (a description's
time grid, tracks and lanes), ``pickles.py`` (the restricted unpickler).
"""

from retrospect.data.sources.scenarionet.description import SCENARIONET_TYPES
from retrospect.data.sources.scenarionet.pickles import RestrictedUnpickler, UnsafePickleError, load_scenario_pickle
from retrospect.data.sources.scenarionet.source import CONFIG, ScenarioNetSource, ScenarioNetSourceConfig

__all__ = ["CONFIG", "SCENARIONET_TYPES", "RestrictedUnpickler", "ScenarioNetSource", "ScenarioNetSourceConfig",
           "UnsafePickleError", "load_scenario_pickle"]
