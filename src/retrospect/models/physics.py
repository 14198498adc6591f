"""Physics references: kinematic extrapolations of the target's last measured state, with nothing to train.

They sit behind the ``Predictor`` interface, so the system scores them with the same metrics, and a head can be
trained on top of one as a frozen predictor (no checkpoint: it has no parameters).

State (the nuScenes devkit's conventions, ``nuscenes.prediction.helper``, which differences annotations 0.5 s
apart): from the target's latest valid history point ``l`` and the latest valid one at least
``estimation_interval`` seconds before it, ``j``: speed = |p_l - p_j| / t, yaw rate = wrap(yaw_l - yaw_j) / t and
acceleration = (speed_l - speed_j) / t, with speed_j estimated the same way from ``j`` (t = the time from j to l).
The heading is the heading feature at ``l``. A quantity that cannot be estimated (too short a track, or a gap over
``max_gap`` seconds, the devkit's ``max_time_diff``) is 0, as the devkit turns its NaN into 0. If the current point
itself is missing, the motion starts from ``l`` and the prediction is read off at the future times. Only positions
and headings enter: the velocity features are not used (some sources derive them with centred differences).

Motion: the devkit's discrete scheme at the data's time step (its 0.5 s at 2 Hz): every step moves by
``dt * speed`` along the current yaw, then speed and yaw change by ``dt * acceleration`` and ``dt * yaw_rate``.
Constant acceleration + heading is the closed form ``v t + a t^2 / 2`` along the heading, as in the devkit.

``modes``:
  * ``fan``: one mode per ``FanMode`` of ``fan`` (the first K): constant speed (a factor of the estimated one) and
    a constant yaw rate (a fixed one, plus the estimated one when the mode follows the current turn) until the
    heading has turned by ``max_turn``, then straight on. ``FanMode()`` is constant velocity and heading (the
    devkit's ``ConstantVelocityHeading``). Mode probabilities: the modes' weights, normalised.
  * ``kinematic``: the devkit's four models of the estimated state, in ``KINEMATIC_MODELS`` order, uncapped and
    unclamped as in the devkit (a decelerating mode may reverse). Equal probabilities (the most likely is the first).

``oracle=true`` gives K=1: the mode closest to the ground truth by the devkit ``PhysicsOracle``'s criterion (the
Frobenius norm of the path error, over the valid future points). It is the one predictor whose ``forward`` reads
``inputs.target_future``: an upper bound of the physics models, never a deployable predictor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, List, Sequence

import torch
from omegaconf import MISSING

from retrospect.config.options import options_config
from retrospect.data.geometry import wrap_angle
from retrospect.models.base import Prediction, Predictor, StepInputs
from retrospect.models.layers import PredictorConfigError, check_inputs

MODE_SETS = ("fan", "kinematic")
SPEED_ESTIMATES = ("backward", "second_order")
#: ``modes=kinematic``, in output order.
KINEMATIC_MODELS = (
    "constant_velocity_heading",
    "constant_acceleration_heading",
    "constant_speed_yaw_rate",
    "constant_magnitude_acceleration_yaw_rate",
)


@dataclass
class FanMode:
    """One mode of ``modes=fan``."""

    speed_factor: float = 1.0  # constant speed = this x the estimated speed
    yaw_rate: float = 0.0  # rad/s, left positive
    follow_yaw_rate: bool = False  # add the estimated yaw rate: keep turning as the target turns now
    weight: float = 1.0  # prior weight, normalised over the modes used


@dataclass
class PhysicsPredictorConfig:
    """Schema of ``conf/model/{constant_velocity,physics_fan,physics_oracle}.yaml`` (``schema/model/physics``)."""

    _target_: str = "retrospect.models.physics.PhysicsPredictor"
    num_modes: int = MISSING  # K
    future_len: int = MISSING  # T_f
    history_len: int = MISSING  # T_h
    dt: float = MISSING  # seconds between points (data.dt)
    modes: str = "fan"  # fan | kinematic
    fan: List[FanMode] = field(default_factory=lambda: [FanMode()])
    max_turn: float = math.pi / 2  # rad: a fan mode's heading change at which its turn ends
    oracle: bool = False  # K=1: the mode closest to the ground truth (devkit PhysicsOracle)
    estimation_interval: float = 0.5  # s between the points differenced (the devkit's 2 Hz annotations)
    max_gap: float = 1.5  # s: no estimate over a longer gap (devkit max_time_diff)
    speed_estimate: str = "backward"  # backward (devkit) | second_order (see estimate_state)
    scale: float = 1.0  # constant Laplace scale (m) of every point; no metric uses it


CONFIG = PhysicsPredictorConfig


@dataclass
class KinematicState:
    """The target's state at its latest valid history point, per sample (N,): position (N, 2) and heading in the
    sample's frame, speed (m/s), yaw rate (rad/s), acceleration (m/s^2); ``lag`` (N,) long: history points
    between that point and the current time (0 when the current point is valid)."""

    position: torch.Tensor
    heading: torch.Tensor
    speed: torch.Tensor
    yaw_rate: torch.Tensor
    acceleration: torch.Tensor
    lag: torch.Tensor


def _latest_valid_at_or_before(valid: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """valid (N, H) bool, index (N,) long -> (N,) the latest valid point <= index, -1 where there is none."""
    steps = torch.arange(valid.shape[-1], device=valid.device)
    candidate = valid & (steps <= index[:, None])
    return torch.where(candidate, steps, torch.full_like(steps, -1)).amax(-1)


def estimate_state(
    history: torch.Tensor,
    valid: torch.Tensor,
    dt: float,
    interval_steps: int,
    max_gap_steps: int,
    speed_estimate: str = "backward",
) -> KinematicState:
    """The devkit-style state of one agent per sample: history (N, H, 6) ``AGENT_FEATURES``, valid (N, H).

    ``speed_estimate``: ``backward`` the mean speed over the last interval (the devkit's); ``second_order`` that
    speed carried half an interval forward with the estimated acceleration, to the latest point (on a line,
    ``(3 p_l - 4 p_j + p_i) / 2t``, the second-order backward difference), where there is an acceleration.
    """
    n, h, _ = history.shape
    rows = torch.arange(n, device=history.device)
    last = _latest_valid_at_or_before(valid, torch.full((n,), h - 1, device=valid.device))
    prev = _latest_valid_at_or_before(valid, last - interval_steps)
    before = _latest_valid_at_or_before(valid, prev - interval_steps)
    has_last = last >= 0
    has_prev = has_last & (prev >= 0) & (last - prev <= max_gap_steps)
    has_before = has_prev & (before >= 0) & (prev - before <= max_gap_steps)

    def at(index: torch.Tensor) -> torch.Tensor:  # (N, 6) features at a per-sample index (anything where absent)
        return history[rows, index.clamp_min(0)]

    p_last, p_prev, p_before = at(last), at(prev), at(before)
    yaw_last = torch.atan2(p_last[:, 3], p_last[:, 2])
    yaw_prev = torch.atan2(p_prev[:, 3], p_prev[:, 2])
    t_last = ((last - prev).clamp_min(1) * dt).to(history.dtype)
    t_prev = ((prev - before).clamp_min(1) * dt).to(history.dtype)
    zero = history.new_zeros(n)
    speed = torch.where(has_prev, (p_last[:, :2] - p_prev[:, :2]).norm(dim=-1) / t_last, zero)
    speed_prev = torch.where(has_before, (p_prev[:, :2] - p_before[:, :2]).norm(dim=-1) / t_prev, zero)
    acceleration = torch.where(has_before, (speed - speed_prev) / t_last, zero)
    if speed_estimate == "second_order":  # a stopping target does not reverse
        speed = (speed + 0.5 * acceleration * t_last).clamp_min(0.0)
    return KinematicState(
        position=torch.where(has_last[:, None], p_last[:, :2], history.new_zeros(n, 2)),
        heading=torch.where(has_last, yaw_last, zero),
        speed=speed,
        yaw_rate=torch.where(has_prev, wrap_angle(yaw_last - yaw_prev) / t_last, zero),
        acceleration=acceleration,
        lag=torch.where(has_last, h - 1 - last, torch.zeros_like(last)),
    )


def step_rollout(
    state: KinematicState,
    speed: torch.Tensor,
    yaw_rate: torch.Tensor,
    acceleration: torch.Tensor,
    num_steps: int,
    dt: float,
    max_turn: float = math.inf,
) -> torch.Tensor:
    """The devkit's discrete motion: speed, yaw_rate, acceleration (N, M) -> positions (N, M, num_steps, 2) after
    each step. Step m moves ``dt * (speed + m dt acceleration)`` along ``heading + clamp(m dt yaw_rate, +-max_turn)``."""
    m = torch.arange(num_steps, device=speed.device, dtype=speed.dtype) * dt  # the time each step starts
    turned = (yaw_rate[..., None] * m).clamp(-max_turn, max_turn)
    yaw = state.heading[:, None, None] + turned
    distance = dt * (speed[..., None] + acceleration[..., None] * m)
    moves = torch.stack([distance * yaw.cos(), distance * yaw.sin()], dim=-1)
    return state.position[:, None, None] + moves.cumsum(dim=2)


def constant_acceleration_heading(state: KinematicState, num_steps: int, dt: float) -> torch.Tensor:
    """(N, 1, num_steps, 2): ``v t + a t^2 / 2`` along the heading at t = dt, 2 dt, ..."""
    t = torch.arange(1, num_steps + 1, device=state.speed.device, dtype=state.speed.dtype) * dt
    distance = state.speed[:, None] * t + 0.5 * state.acceleration[:, None] * t * t
    direction = torch.stack([state.heading.cos(), state.heading.sin()], dim=-1)
    return (state.position[:, None] + distance[..., None] * direction[:, None])[:, None]


def fan_modes(fan: Sequence[Any]) -> list[FanMode]:
    """``FanMode``s from the config's entries (mappings with FanMode's keys), checked."""
    modes = []
    for i, entry in enumerate(fan):
        try:
            mode = entry if isinstance(entry, FanMode) else FanMode(**entry)
        except TypeError as e:
            raise PredictorConfigError(f"model.fan[{i}] = {entry!r}: expected keys of FanMode ({e})") from None
        numbers = all(isinstance(v, (int, float)) for v in (mode.speed_factor, mode.yaw_rate, mode.weight))
        if not numbers or not mode.speed_factor >= 0 or not mode.weight > 0:
            raise PredictorConfigError(f"model.fan[{i}]: numbers with speed_factor >= 0 and weight > 0, got {mode}")
        modes.append(mode)
    if not modes:
        raise PredictorConfigError("model.fan is empty: give at least one mode ({speed_factor: 1.0} at least)")
    return modes


class PhysicsPredictor(Predictor):
    """Kinematic modes of the target's estimated state (module docstring); no parameters.
    ``Prediction.aux``: ``state`` (the ``KinematicState``); with ``oracle``, ``chosen`` (N,) the picked mode."""

    Config = PhysicsPredictorConfig

    def __init__(self, config: PhysicsPredictorConfig | None = None, /, **options: Any) -> None:
        """From a ``PhysicsPredictorConfig`` or, as Hydra instantiates ``model``, from its fields."""
        super().__init__()
        cfg = self.config = options_config(PhysicsPredictorConfig, config, options, "model.")
        num_modes, dt, modes, oracle = cfg.num_modes, cfg.dt, cfg.modes, cfg.oracle
        if modes not in MODE_SETS:
            raise PredictorConfigError(f"model.modes={modes!r}: expected one of {MODE_SETS}")
        if cfg.speed_estimate not in SPEED_ESTIMATES:
            raise PredictorConfigError(f"model.speed_estimate={cfg.speed_estimate!r}: expected one of {SPEED_ESTIMATES}")
        if not (dt > 0 and cfg.estimation_interval > 0 and cfg.scale > 0 and cfg.max_turn > 0 and cfg.max_gap > 0):
            raise PredictorConfigError(
                f"model: dt={dt}, estimation_interval={cfg.estimation_interval}, max_gap={cfg.max_gap}, scale={cfg.scale} "
                f"and max_turn={cfg.max_turn} must all be positive"
            )
        self.num_modes, self.future_len, self.history_len, self.dt = num_modes, cfg.future_len, cfg.history_len, dt
        self.modes, self.oracle, self.scale, self.max_turn = modes, oracle, cfg.scale, cfg.max_turn
        self.speed_estimate = cfg.speed_estimate
        self.interval_steps = max(1, round(cfg.estimation_interval / dt))
        self.max_gap_steps = int(math.floor(cfg.max_gap / dt + 1e-6))
        fan = fan_modes(cfg.fan) if modes == "fan" else []
        if oracle:
            allowed, what = (1, 1), "model.oracle=true picks one mode"
        elif modes == "kinematic":
            allowed, what = (len(KINEMATIC_MODELS),) * 2, f"model.modes=kinematic predicts {len(KINEMATIC_MODELS)}"
        else:
            allowed, what = (1, len(fan)), f"model.modes=fan predicts the first K of model.fan's {len(fan)} modes"
        if not allowed[0] <= num_modes <= allowed[1]:
            want = allowed[0] if allowed[0] == allowed[1] else f"1..{allowed[1]}"
            raise PredictorConfigError(
                f"{what}, but K={num_modes}: set K={want} (model=constant_velocity and model=physics_oracle take "
                "K=1, model=physics_fan K up to the length of its fan)"
            )
        if modes == "fan" and not oracle:
            fan = fan[:num_modes]
        # fixed data rebuilt from the config, not state: never in a checkpoint
        grid = [[m.speed_factor, m.yaw_rate, float(m.follow_yaw_rate), m.weight] for m in fan]
        self.register_buffer("fan_grid", torch.tensor(grid, dtype=torch.float32).view(-1, 4), persistent=False)

    def state(self, inputs: StepInputs) -> KinematicState:
        return estimate_state(inputs.agent_history[:, 0], inputs.agent_history_valid[:, 0], self.dt,
                              self.interval_steps, self.max_gap_steps, self.speed_estimate)  # fmt: skip

    def candidates(self, state: KinematicState) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (every mode's positions at the future times (N, M, F, 2), their logits (N, M))."""
        n, f, dt = state.speed.shape[0], self.future_len, self.dt
        steps = f + int(state.lag.max())  # from the latest valid point, past the current time, to the horizon
        if self.modes == "fan":
            grid = self.fan_grid.to(state.speed.dtype)
            speed = state.speed[:, None] * grid[:, 0]
            yaw_rate = grid[:, 1] + grid[:, 2] * state.yaw_rate[:, None]
            paths = step_rollout(state, speed, yaw_rate, torch.zeros_like(speed), steps, dt, self.max_turn)
            logits = (grid[:, 3] / grid[:, 3].sum()).log().expand(n, -1)
        else:
            v, w, a = state.speed[:, None], state.yaw_rate[:, None], state.acceleration[:, None]
            paths = torch.cat([
                step_rollout(state, v, torch.zeros_like(w), torch.zeros_like(a), steps, dt),
                constant_acceleration_heading(state, steps, dt),
                step_rollout(state, v, w, torch.zeros_like(a), steps, dt),
                step_rollout(state, v, w, a, steps, dt),
            ], dim=1)  # fmt: skip
            logits = paths.new_zeros(n, len(KINEMATIC_MODELS))
        # future point i (1-based) lies lag + i steps after the latest valid point
        index = state.lag[:, None] + torch.arange(f, device=paths.device)  # (N, F)
        m = paths.shape[1]
        return paths.gather(2, index[:, None, :, None].expand(n, m, f, 2)), logits

    def forward(self, inputs: StepInputs) -> Prediction:
        check_inputs(inputs, self.history_len, "PhysicsPredictor.forward")
        state = self.state(inputs)
        loc, logits = self.candidates(state)
        aux: dict = {"state": state}
        if self.oracle:
            loc, aux["chosen"] = closest_to_truth(loc, inputs.target_future, inputs.target_future_valid)
            logits = loc.new_zeros(loc.shape[0], 1)
        return Prediction(loc=loc, scale=torch.full_like(loc, self.scale), logits=logits, aux=aux)


def closest_to_truth(loc: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The devkit PhysicsOracle's choice: loc (N, M, F, 2) -> (N, 1, F, 2) the mode of least Frobenius norm of its
    error over the valid points (ties: the first), and that mode (N,)."""
    sq = ((loc - target[:, None]) ** 2).sum(-1)
    sq = torch.where(valid[:, None], sq, torch.zeros_like(sq)).sum(-1)  # (N, M)
    chosen = sq.argmin(-1)
    return loc[torch.arange(loc.shape[0], device=loc.device), chosen][:, None], chosen
