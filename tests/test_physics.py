"""Physics references (models/physics.py): the nuScenes devkit's own baselines on synthetic tracks, the fan's
kinematics, named config errors, and evaluation / head training through the closed-loop system."""

from __future__ import annotations

import math

import lightning as L
import numpy as np
import pytest
import torch
from nuscenes.prediction import PredictHelper
from nuscenes.prediction.models import physics as devkit
from pyquaternion import Quaternion

from retrospect.data.datamodule import RolloutDataModule
from retrospect.data.geometry import to_frame, wrap_angle
from retrospect.errors import NothingToTrainError
from retrospect.metrics.displacement import RolloutDisplacementMetrics
from retrospect.models.base import StepInputs
from retrospect.models.layers import PredictorConfigError, PredictorInputError
from retrospect.models.physics import KINEMATIC_MODELS, FanMode, PhysicsPredictor
from retrospect.systems.closed_loop import ClosedLoopSystem
from retrospect.train import build_system
from synthetic import SyntheticSource
from test_config import compose_train

STEPS = 5


# -- the devkit on an in-memory nuScenes ------------------------------------------------------------------------
class FakeNuScenes:
    """The two tables PredictHelper reads (``sample``, ``sample_annotation``) for one instance, ``car``: an
    annotation at every sample where ``present``, linked by prev/next as the devkit links them across gaps."""

    def __init__(self, xy: np.ndarray, yaw: np.ndarray, present: np.ndarray, dt: float):
        self.sample = [{"token": f"s{t}", "timestamp": round(t * dt * 1e6)} for t in range(len(xy))]
        kept = np.flatnonzero(present)
        self.sample_annotation = [
            {"token": f"a{t}", "sample_token": f"s{t}", "instance_token": "car",
             "translation": [float(xy[t, 0]), float(xy[t, 1]), 0.0],
             "rotation": list(Quaternion(axis=[0.0, 0.0, 1.0], radians=float(yaw[t])).elements),
             "prev": f"a{kept[i - 1]}" if i else "", "next": f"a{kept[i + 1]}" if i + 1 < len(kept) else ""}
            for i, t in enumerate(kept)
        ]  # fmt: skip
        self.tables = {"sample": {r["token"]: r for r in self.sample},
                       "sample_annotation": {r["token"]: r for r in self.sample_annotation}}  # fmt: skip

    def get(self, table: str, token: str) -> dict:
        return self.tables[table][token]


def synthetic_track(seed: int, num_points: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """World positions (T, 2) and headings (T,) of a target whose speed and yaw rate both vary (no physics model
    holds exactly), far from the origin, starting near the +-pi seam; the heading is not quite the direction of
    motion (the devkit uses the annotated heading)."""
    rng = np.random.default_rng(seed)
    t = np.arange(num_points) * dt
    speed = rng.uniform(3, 12) + rng.uniform(-3, 3) * np.sin(rng.uniform(0.2, 1.0) * t + rng.uniform(0, 6))
    yaw_rate = rng.uniform(-0.4, 0.4) * np.cos(rng.uniform(0.1, 0.5) * t) + rng.uniform(-0.1, 0.1)
    motion = np.pi - 0.4 + np.cumsum(yaw_rate) * dt
    steps = np.stack([np.cos(motion), np.sin(motion)], -1) * (speed * dt)[:, None]
    xy = np.array([1200.0, -800.0]) + np.cumsum(steps, axis=0)
    return xy, wrap_angle(motion + rng.normal(0.0, 0.03, num_points))


def step_inputs(xy, heading, present, current: int, history: int, future: int, lanes: int = 1) -> StepInputs:
    """One sample's StepInputs in the target-centric frame at ``current`` (target only; velocity features are
    garbage, to show they are never read)."""
    pose = np.array([*xy[current], heading[current]])
    window = slice(current - history, current + 1)
    hist = np.zeros((1, 1, history + 1, 6), np.float32)
    hist[0, 0, :, :2] = to_frame(xy[window], pose)
    hist[0, 0, :, 2] = np.cos(heading[window] - pose[2])
    hist[0, 0, :, 3] = np.sin(heading[window] - pose[2])
    hist[0, 0, :, 4:] = 99.0
    valid = present[window].copy()
    hist[0, 0, ~valid] = 0.0
    fut = to_frame(xy[current + 1 : current + 1 + future], pose)
    return StepInputs(
        agent_history=torch.from_numpy(hist),
        agent_history_valid=torch.from_numpy(valid)[None, None],
        agent_type=torch.zeros(1, 1, dtype=torch.long),
        agent_size=torch.ones(1, 1, 2),
        agent_mask=torch.ones(1, 1, dtype=torch.bool),
        lanes=torch.zeros(1, lanes, 5, 2),
        lane_attributes=torch.zeros(1, lanes, 3),
        lane_valid=torch.zeros(1, lanes, dtype=torch.bool),
        target_future=torch.from_numpy(fut.astype(np.float32))[None],
        target_future_valid=torch.ones(1, future, dtype=torch.bool),
    )


def kinematic(dt: float, history: int, future: int, **kw) -> PhysicsPredictor:
    args = dict(num_modes=len(KINEMATIC_MODELS), future_len=future, history_len=history, dt=dt, modes="kinematic")
    return PhysicsPredictor(**{**args, **kw})


DEVKIT_PATHS = {  # our KINEMATIC_MODELS order
    "constant_velocity_heading": devkit._constant_velocity_heading_from_kinematics,
    "constant_acceleration_heading": devkit._constant_acceleration_and_heading,
    "constant_speed_yaw_rate": devkit._constant_speed_and_yaw_rate,
    "constant_magnitude_acceleration_yaw_rate": devkit._constant_magnitude_accel_and_yaw_rate,
}


# history gaps: none; the last point but one (velocity over 1 s); two (1.5 s, still estimated); three (2 s: the
# devkit gives NaN -> 0, everything stands still)
@pytest.mark.parametrize("missing", [(), (3,), (2, 3), (1, 2, 3)])
def test_kinematic_modes_and_oracle_match_the_devkit_at_2hz(missing):
    history, future, current, dt = 4, 12, 4, 0.5
    cvh = system("constant_velocity_heading", 1).predictor
    assert (cvh.history_len, cvh.future_len, cvh.dt) == (history, future, dt)
    chosen = set()
    for seed in range(8):
        xy, heading = synthetic_track(seed, current + 1 + future, dt)
        present = np.ones(len(xy), bool)
        present[list(missing)] = False
        helper = PredictHelper(FakeNuScenes(xy, heading, present, dt))
        pose = np.array([*xy[current], heading[current]])
        token = f"car_s{current}"
        kin = devkit._kinematics_from_tokens(helper, "car", f"s{current}")
        expected = np.stack([to_frame(fn(kin, 6.0, 2), pose) for fn in DEVKIT_PATHS.values()])
        inputs = step_inputs(xy, heading, present, current, history, future)

        got = kinematic(dt, history, future)(inputs)
        np.testing.assert_allclose(got.loc[0].numpy(), expected, atol=2e-3)
        np.testing.assert_allclose(got.aux["state"].speed.item(), kin[6], rtol=1e-4, atol=1e-4)

        cv = cvh(inputs)  # conf/model/constant_velocity_heading.yaml
        cv_devkit = devkit.ConstantVelocityHeading(6.0, helper)(token).prediction[0]
        np.testing.assert_allclose(cv.loc[0, 0].numpy(), to_frame(cv_devkit, pose), atol=2e-3)

        oracle = kinematic(dt, history, future, num_modes=1, oracle=True)(inputs)
        oracle_devkit = devkit.PhysicsOracle(6.0, helper)(token).prediction[0]
        np.testing.assert_allclose(oracle.loc[0, 0].numpy(), to_frame(oracle_devkit, pose), atol=2e-3)
        chosen.add(int(oracle.aux["chosen"]))
        if len(missing) == 3:  # no estimate: the devkit and we both stand still
            assert float(got.loc.abs().max()) < 1e-6
    if len(missing) < 3:  # the tracks exercise the oracle's choice
        assert len(chosen) > 1


def test_kinematic_modes_match_the_devkit_at_10hz_estimated_at_2hz():
    """INTERACTION-like timing: estimated from points 0.5 s apart (the devkit's annotations: every 5th point),
    integrated at the data's 0.1 s (the devkit's functions at sampled_at=10)."""
    history, future, current, dt = 10, 30, 10, 0.1
    for seed in range(4):
        xy, heading = synthetic_track(seed, current + 1 + future, dt)
        present = np.ones(len(xy), bool)
        at_2hz = slice(0, current + 1, 5)
        helper = PredictHelper(FakeNuScenes(xy[at_2hz], heading[at_2hz], present[at_2hz], 0.5))
        kin = devkit._kinematics_from_tokens(helper, "car", f"s{current // 5}")
        pose = np.array([*xy[current], heading[current]])
        # (np.arange's float steps may give a 31st point: only the first 30 are the horizon)
        expected = np.stack([to_frame(fn(kin, 3.0, 10)[:future], pose) for fn in DEVKIT_PATHS.values()])
        got = kinematic(dt, history, future)(step_inputs(xy, heading, present, current, history, future))
        np.testing.assert_allclose(got.loc[0].numpy(), expected, atol=2e-3)


# -- our own conventions ----------------------------------------------------------------------------------------
def straight_track(speed0: float, accel: float, num_points: int, dt: float):
    t = np.arange(num_points) * dt
    s = speed0 * t + 0.5 * accel * t**2
    return np.stack([s, np.zeros_like(s)], -1) + np.array([10.0, 5.0]), np.zeros(num_points)


def test_second_order_speed_is_the_current_speed_under_constant_acceleration():
    dt, history, current = 0.5, 4, 4
    xy, heading = straight_track(6.0, 1.5, 20, dt)
    inputs = step_inputs(xy, heading, np.ones(20, bool), current, history, 12)
    now = 6.0 + 1.5 * current * dt
    second = PhysicsPredictor(num_modes=1, future_len=12, history_len=history, dt=dt, speed_estimate="second_order").state(inputs)
    backward = PhysicsPredictor(num_modes=1, future_len=12, history_len=history, dt=dt, speed_estimate="backward").state(inputs)
    assert second.speed.item() == pytest.approx(now, abs=1e-4)
    assert backward.speed.item() == pytest.approx(now - 1.5 * dt / 2, abs=1e-4)  # the mean over the last 0.5 s
    assert second.acceleration.item() == pytest.approx(1.5, abs=1e-4)


@pytest.mark.parametrize("estimate", ["backward", "second_order"])
def test_a_missing_current_point_extrapolates_from_the_latest_valid_one(estimate):
    dt, history, current = 0.5, 4, 4
    xy, heading = straight_track(8.0, 0.0, 20, dt)
    present = np.ones(20, bool)
    full = step_inputs(xy, heading, present, current, history, 12)
    present[current] = False
    gap = step_inputs(xy, heading, present, current, history, 12)
    model = PhysicsPredictor(num_modes=1, future_len=12, history_len=history, dt=dt, speed_estimate=estimate)
    assert gap.agent_history_valid[0, 0, -1].item() is False
    assert int(model.state(gap).lag) == 1
    torch.testing.assert_close(model(gap).loc, model(full).loc, atol=1e-4, rtol=0)
    torch.testing.assert_close(model(full).loc[0, 0, :, 0], torch.arange(1, 13) * dt * 8.0)


def test_fan_modes_turn_until_max_turn_and_carry_their_prior():
    dt, history = 0.5, 4
    xy, heading = straight_track(10.0, 0.0, 20, dt)
    inputs = step_inputs(xy, heading, np.ones(20, bool), 4, history, 12)
    fan = [FanMode(weight=3.0), FanMode(speed_factor=0.5, weight=1.0), FanMode(yaw_rate=1.0, weight=1.0),
           FanMode(yaw_rate=-1.0, weight=1.0)]  # fmt: skip
    pred = PhysicsPredictor(num_modes=4, future_len=12, history_len=history, dt=dt, fan=fan, max_turn=math.pi / 2)(inputs)
    loc = pred.loc[0]
    torch.testing.assert_close(pred.probs[0], torch.tensor([0.5, 1 / 6, 1 / 6, 1 / 6]))
    assert torch.allclose(loc[1], loc[0] * 0.5, atol=1e-4)  # half the speed, same line
    # left / right; the first step still goes along the heading (the devkit's scheme turns after each step)
    assert loc[2, 0, 1] == 0 and (loc[2, 1:, 1] > 0).all() and (loc[3, 1:, 1] < 0).all()
    torch.testing.assert_close(loc[2, :, 1], -loc[3, :, 1])
    last_move = loc[2, -1] - loc[2, -2]  # the turn has ended at 90 degrees: heading +y at 5 m per step
    torch.testing.assert_close(last_move, torch.tensor([0.0, 5.0]), atol=1e-4, rtol=0)
    # K=3 takes the fan's first three, renormalised
    first3 = PhysicsPredictor(num_modes=3, future_len=12, history_len=history, dt=dt, fan=fan)(inputs)
    torch.testing.assert_close(first3.loc[0], loc[:3])
    torch.testing.assert_close(first3.probs[0], torch.tensor([0.6, 0.2, 0.2]))


def test_follow_yaw_rate_keeps_the_current_turn():
    dt, history = 0.5, 4
    xy, heading = synthetic_track(3, 20, dt)
    inputs = step_inputs(xy, heading, np.ones(20, bool), 4, history, 12)
    follow = PhysicsPredictor(num_modes=1, future_len=12, history_len=history, dt=dt,
                              fan=[FanMode(follow_yaw_rate=True)], max_turn=1e3)
    csyr = kinematic(dt, history, 12)(inputs).loc[:, 2:3]  # constant speed + yaw rate
    torch.testing.assert_close(follow(inputs).loc, csyr)


def test_nothing_to_learn_and_forward_ignores_the_future_except_the_oracle():
    xy, heading = synthetic_track(1, 20, 0.5)
    inputs = step_inputs(xy, heading, np.ones(20, bool), 4, 4, 12)
    tampered = StepInputs(**{**inputs.__dict__, "target_future": inputs.target_future + 30.0})
    fan = PhysicsPredictor(num_modes=4, future_len=12, history_len=4, dt=0.5, modes="kinematic")
    assert sum(p.numel() for p in fan.parameters()) == 0 and not fan.state_dict()
    torch.testing.assert_close(fan(inputs).loc, fan(tampered).loc)
    losses = fan.loss(fan(inputs), inputs)
    assert torch.isfinite(losses["total"]) and not losses["total"].requires_grad
    oracle = PhysicsPredictor(num_modes=1, future_len=12, history_len=4, dt=0.5, modes="kinematic", oracle=True)
    assert not torch.equal(oracle(inputs).loc, oracle(StepInputs(**{**inputs.__dict__,
                           "target_future": -inputs.target_future})).loc)  # fmt: skip


@pytest.mark.parametrize(
    "kwargs,words",
    [
        (dict(num_modes=5), "K=1"),  # one fan entry
        (dict(num_modes=2, oracle=True, modes="kinematic"), "K=1"),
        (dict(num_modes=5, modes="kinematic"), "K=4"),
        (dict(modes="kinematics"), "model.modes"),
        (dict(fan=[{"speed": 1.0}]), "model.fan[0]"),
        (dict(fan=[FanMode(speed_factor=-1.0)]), "speed_factor"),
        (dict(fan=[]), "model.fan is empty"),
        (dict(speed_estimate="forward"), "model.speed_estimate"),
        (dict(dt=0.0), "positive"),
    ],
)
def test_bad_settings_are_named_errors(kwargs, words):
    args = dict(num_modes=1, future_len=12, history_len=4, dt=0.5)
    with pytest.raises(PredictorConfigError, match=words.replace("[", r"\[").replace("]", r"\]")):
        PhysicsPredictor(**{**args, **kwargs})


def test_wrong_history_length_is_a_named_error():
    xy, heading = synthetic_track(0, 20, 0.5)
    model = PhysicsPredictor(num_modes=1, future_len=12, history_len=6, dt=0.5)
    with pytest.raises(PredictorInputError, match="history_len"):
        model(step_inputs(xy, heading, np.ones(20, bool), 4, 4, 12))


# -- configs and the closed-loop system -------------------------------------------------------------------------
@pytest.mark.parametrize("model,k", [("constant_velocity", 1), ("constant_velocity_heading", 1), ("physics_fan", 5),
                                     ("physics_fan", 6), ("physics_oracle", 1)])  # fmt: skip
def test_configs_compose_with_a_head_on_a_frozen_predictor_and_no_checkpoint(model, k):
    cfg = compose_train([f"model={model}", f"K={k}", "head=ret_c", "system.freeze_predictor=true", "B=3"])
    assert cfg.system.predictor_checkpoint is None
    sys_ = build_system(cfg)
    assert sys_.freeze_predictor and sys_.predictor.num_modes == k
    assert sum(p.numel() for p in sys_.predictor.parameters()) == 0


def test_a_typo_in_a_fan_mode_fails_at_composition():
    with pytest.raises(Exception, match="sped_factor"):
        compose_train(["model=physics_fan", "K=5", "model.fan=[{sped_factor:2.0}]"])


def datamodule(tmp_path) -> RolloutDataModule:
    return RolloutDataModule(name="synthetic", dt=0.5, history=4, future=12, steps=STEPS, source=SyntheticSource(),
                             cache_dir=str(tmp_path / "cache"), batch_size=8, eval_batch_size=16, max_lanes=20)  # fmt: skip


def system(model: str, k: int, head: str = "none", *extra: str):
    return build_system(compose_train([f"model={model}", f"K={k}", f"head={head}", "B=3", "data.history=4",
                                       "data.future=12", f"data.steps={STEPS}", "head.dim=32", *extra]))  # fmt: skip


def trainer(tmp_path, **kw) -> L.Trainer:
    args = dict(max_epochs=1, limit_train_batches=3, logger=False, enable_checkpointing=False,
                enable_progress_bar=False, enable_model_summary=False, accelerator="cpu", num_sanity_val_steps=0,
                default_root_dir=str(tmp_path))  # fmt: skip
    return L.Trainer(**{**args, **kw})


@pytest.mark.parametrize("model,k", [("constant_velocity", 1), ("physics_fan", 5)])
def test_validation_through_the_system_scores_the_predictor_itself(model, k, tmp_path):
    dm = datamodule(tmp_path)
    sys_ = system(model, k)
    trainer(tmp_path).validate(sys_, datamodule=dm, verbose=False)
    got = sys_.results["val"]["minADE"]
    expected = RolloutDisplacementMetrics(num_steps=STEPS, k=k)
    with torch.no_grad():
        for batch in dm.val_dataloader():
            pred = sys_.predictor(StepInputs.from_batch(batch))
            s = batch.num_scenarios
            expected.update(pred.loc.view(s, STEPS, k, 12, 2), pred.probs.view(s, STEPS, k), batch.target_future,
                            batch.target_future_valid)  # fmt: skip
    np.testing.assert_allclose(got, expected.compute()["minADE"].numpy(), rtol=1e-6)
    assert all(v > 0 for v in got)


def test_training_with_nothing_to_train_is_refused_by_name(tmp_path):
    with pytest.raises(NothingToTrainError, match="retrospect.eval"):
        trainer(tmp_path).fit(system("constant_velocity", 1), datamodule=datamodule(tmp_path))


def test_a_head_trains_on_the_frozen_physics_predictor(tmp_path):
    L.seed_everything(0)
    sys_ = system("physics_fan", 5, "ret_c", "system.freeze_predictor=true")
    before = {k: v.clone() for k, v in sys_.state_dict().items()}
    dm = datamodule(tmp_path)
    fit = trainer(tmp_path, limit_val_batches=1)
    fit.fit(sys_, datamodule=dm)
    changed = [k for k, v in sys_.state_dict().items() if not torch.equal(v, before[k])]
    assert changed and all(k.startswith("head.") for k in changed)
    assert all(math.isfinite(v) for v in sys_.results["val"]["minADE"])
    # its checkpoint holds the head alone and rebuilds the same system
    fit.save_checkpoint(tmp_path / "head.ckpt")
    loaded = ClosedLoopSystem.load_from_checkpoint(str(tmp_path / "head.ckpt"), map_location="cpu").eval()
    batch = next(iter(dm.val_dataloader()))
    with torch.no_grad():
        torch.testing.assert_close(loaded(batch), sys_.eval()(batch))
