"""The leader selection of the OOD agent dropout: the car the target follows, whoever it is at each frame."""

from __future__ import annotations

import numpy as np

from retrospect.data.rollout import RolloutSample
from retrospect.data.transforms import AgentDropout, leaders


def straight_road(frames: int = 20) -> RolloutSample:
    """Target along +x at 10 m/s; 1: 20 m ahead in its lane (gone after frame 9); 2: 40 m ahead in its lane;
    3: 5 m ahead in the next lane (3.5 m left); 4: 15 m behind in its lane."""
    t = np.arange(frames) * 0.5
    start = {0: (0.0, 0.0), 1: (20.0, 0.0), 2: (40.0, 0.3), 3: (5.0, 3.5), 4: (-15.0, 0.0)}
    tracks = np.zeros((5, frames, 5), np.float32)
    for a, (x0, y0) in start.items():
        tracks[a, :, 0], tracks[a, :, 1], tracks[a, :, 3] = x0 + 10 * t, y0, 10.0
    valid = np.ones((5, frames), bool)
    valid[1, 10:] = False
    return RolloutSample("road@0", tracks, valid, np.ones((5, 2), np.float32), np.zeros(5, np.int8),
                         np.zeros((0, 5, 2), np.float32), np.zeros((0, 3), np.float32), np.zeros((1, 4), np.int32),
                         np.zeros((1, 3), np.float32), np.zeros(3))  # fmt: skip


def test_leaders_are_the_nearest_ahead_in_the_lane_at_each_frame():
    sample = straight_road()
    assert leaders(sample).tolist() == [0, 1]  # agents 1 then 2 (0-based among the non-target agents)
    assert AgentDropout(1.0, select="leader").dropped(sample).tolist() == [1, 2]
    turned = straight_road()
    turned.tracks[0, :, 2] = np.pi  # the target faces -x: now agent 4 is ahead of it
    assert leaders(turned).tolist() == [3]


def test_leader_dropout_hits_a_fraction_p_of_the_scenarios():
    draws = []
    for i in range(400):
        sample = straight_road()
        sample = RolloutSample(f"road@{i}", *[getattr(sample, f) for f in list(sample.__dataclass_fields__)[1:]])
        draws.append(len(AgentDropout(0.25, seed=1, select="leader").dropped(sample)) > 0)
    assert abs(np.mean(draws) - 0.25) < 0.06
    assert len(AgentDropout(0.0, select="leader").dropped(straight_road())) == 0


def test_what_a_dropout_misses_is_counted():
    road = straight_road()
    alone = RolloutSample("alone@0", road.tracks[:1], road.valid[:1], road.sizes[:1], road.types[:1],
                          *[getattr(road, f) for f in list(road.__dataclass_fields__)[5:]])  # the target only
    counts = AgentDropout(1.0, select="leader").missed([road, alone])
    assert counts == {"rollouts": 2, "rollouts_missing_agents": 1, "agents": 4, "agents_missed": 2}
    assert AgentDropout(1.0).missed([road])["agents_missed"] == 4  # random, p=1: every non-target agent
    assert AgentDropout(0.0).missed([road])["agents_missed"] == 0


def test_every_dropout_selection_passes_the_schemas():
    """The selections are declared once (transforms.SELECTIONS): ``eval=ood_leader`` and ``data.agent_dropout_select``
    admit each of them."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from retrospect.config.schema import project_root, register_configs
    from retrospect.config.validation import range_problems
    from retrospect.data.transforms import SELECTIONS

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=f"{project_root()}/conf", version_base="1.3"):
        for name in ("ood", "ood_nearest", "ood_leader"):
            cfg = compose("eval", overrides=[f"eval={name}", "model=constant_velocity", "K=1"])
            assert range_problems(cfg) == [], name
        for select in SELECTIONS:
            cfg = compose("eval", overrides=[f"data.agent_dropout_select={select}", f"eval.agent_dropout_select={select}",
                                             "model=constant_velocity", "K=1"])  # fmt: skip
            assert range_problems(cfg) == [], select
    GlobalHydra.instance().clear()
