"""Predictors (LAformer, GRU) and their loss pieces: shapes, determinism, masking, no-lane data, overfitting."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import torch.nn.functional as F
from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from hydra.utils import instantiate

from retrospect.losses import laplace as L
from retrospect.models.base import Prediction, StepInputs
from retrospect.models.gru_predictor import CONFIG as GRU_CONFIG
from retrospect.models.gru_predictor import GRUPredictor
from retrospect.models.laformer import CONFIG as LAFORMER_CONFIG
from retrospect.models.laformer import LAformer
from retrospect.models.layers import (
    MaskedMultiheadAttention,
    PredictorConfigError,
    PredictorInputError,
    count_parameters,
)

CONF = Path(__file__).resolve().parents[1] / "conf"


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny tensors: a second intra-op thread only adds synchronisation, and the CPU is shared."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def make_inputs(
    n: int = 3, a: int = 4, h: int = 5, l: int = 6, p: int = 5, f: int = 12, seed: int = 0
) -> StepInputs:
    """Random StepInputs in a plausible metric range; the last agent and the last lane of sample 0 are padding."""
    g = torch.Generator().manual_seed(seed)
    hist = torch.randn(n, a, h, 6, generator=g) * 3
    mask = torch.ones(n, a, dtype=torch.bool)
    mask[0, -1] = False
    hist_valid = torch.rand(n, a, h, generator=g) > 0.2
    hist_valid[:, 0, -1] = True
    hist_valid &= mask[:, :, None]
    lane_valid = torch.ones(n, l, dtype=torch.bool)
    lane_valid[0, -1] = False
    fut_valid = torch.ones(n, f, dtype=torch.bool)
    fut_valid[n - 1, -3:] = False
    return StepInputs(
        agent_history=hist * hist_valid[..., None],
        agent_history_valid=hist_valid,
        agent_type=torch.randint(0, 4, (n, a), generator=g),
        agent_size=torch.rand(n, a, 2, generator=g) * 4,
        agent_mask=mask,
        lanes=torch.cumsum(torch.randn(n, l, p, 2, generator=g), dim=2) * 3,
        lane_attributes=torch.rand(n, l, 3, generator=g),
        lane_valid=lane_valid,
        target_future=torch.cumsum(torch.randn(n, f, 2, generator=g), dim=1),
        target_future_valid=fut_valid,
    )


def tiny_laformer(preset: str = "nuscenes", f: int = 12, h: int = 4, k: int = 3) -> LAformer:
    layers, weight = (1, 0.9) if preset == "nuscenes" else (3, 10.0)
    return LAformer(
        num_modes=k,
        future_len=f,
        history_len=h,
        hidden_dim=16,
        fusion_layers=layers,
        fusion_heads=4,
        lane_heads=4,
        topk=2,
        lane_loss_weight=weight,
    )


def tiny_gru(f: int = 12, h: int = 4, k: int = 3) -> GRUPredictor:
    return GRUPredictor(num_modes=k, future_len=f, history_len=h, hidden_dim=16)


MODELS = {
    "laformer_nuscenes": lambda: tiny_laformer("nuscenes"),
    "laformer_argoverse": lambda: tiny_laformer("argoverse"),
    "gru": tiny_gru,
}


def with_lanes(x: StepInputs, lanes: torch.Tensor, attrs: torch.Tensor, valid: torch.Tensor) -> StepInputs:
    return StepInputs(**{**x.__dict__, "lanes": lanes, "lane_attributes": attrs, "lane_valid": valid})


def assert_finite_prediction(p: Prediction, n: int, k: int, f: int) -> None:
    assert p.loc.shape == (n, k, f, 2) and p.scale.shape == (n, k, f, 2) and p.logits.shape == (n, k)
    for t in (p.loc, p.scale, p.logits):
        assert torch.isfinite(t).all()
    assert (p.scale > 0).all()


@pytest.mark.parametrize("name", list(MODELS))
def test_shapes_and_finite_loss(name: str) -> None:
    torch.manual_seed(0)
    model = MODELS[name]()
    x = make_inputs()
    p = model(x)
    assert_finite_prediction(p, 3, 3, 12)
    losses = model.loss(p, x)
    assert "total" in losses and all(v.dim() == 0 and torch.isfinite(v) for v in losses.values())
    parts = sum(v for key, v in losses.items() if key != "total")
    assert torch.allclose(losses["total"], parts)
    if name.startswith("laformer"):
        assert set(losses) == {"reg", "cls", "lane", "offset", "heading", "total"}
        assert p.aux["stage1_loc"].shape == p.loc.shape
        assert p.aux["lane_log_probs"].shape == (3, 12, 6)
        # log-softmax over lanes: probabilities of the real lanes sum to one, padding gets none
        probs = p.aux["lane_log_probs"].exp()
        assert torch.allclose(probs.sum(-1), torch.ones(3, 12), atol=1e-5)
        assert (probs[0, :, -1] == 0).all()


@pytest.mark.parametrize("name", list(MODELS))
def test_eval_forward_is_deterministic(name: str) -> None:
    model = MODELS[name]().eval()
    x = make_inputs()
    with torch.no_grad():
        a, b = model(x), model(x)
    assert torch.equal(a.loc, b.loc) and torch.equal(a.scale, b.scale) and torch.equal(a.logits, b.logits)


@pytest.mark.parametrize("name", list(MODELS))
def test_forward_ignores_target_future(name: str) -> None:
    model = MODELS[name]().eval()
    x = make_inputs()
    y = StepInputs(
        **{
            **x.__dict__,
            "target_future": x.target_future + 100.0,
            "target_future_valid": ~x.target_future_valid,
        }
    )
    with torch.no_grad():
        a, b = model(x), model(y)
    assert torch.equal(a.loc, b.loc) and torch.equal(a.logits, b.logits)


@pytest.mark.parametrize("name", list(MODELS))
@pytest.mark.parametrize("num_lanes", [0, 1])
def test_no_lanes_is_finite(name: str, num_lanes: int) -> None:
    """L = 0, or L = 1 with lane_valid all False: finite outputs, finite loss, finite gradients."""
    torch.manual_seed(0)
    model = MODELS[name]()
    x = make_inputs()
    n = x.lanes.shape[0]
    x = with_lanes(
        x,
        torch.zeros(n, num_lanes, 5, 2),
        torch.zeros(n, num_lanes, 3),
        torch.zeros(n, num_lanes, dtype=torch.bool),
    )
    p = model(x)
    assert_finite_prediction(p, 3, 3, 12)
    losses = model.loss(p, x)
    assert all(torch.isfinite(v) for v in losses.values())
    if "lane" in losses:
        assert losses["lane"].item() == 0.0
    losses["total"].backward()
    assert all(torch.isfinite(q.grad).all() for q in model.parameters() if q.grad is not None)


@pytest.mark.parametrize("name", list(MODELS))
def test_padding_does_not_change_prediction(name: str) -> None:
    """An extra agent slot (mask False) and an extra lane slot (lane_valid False), both holding garbage, leave the
    prediction unchanged."""
    model = MODELS[name]().eval()
    x = make_inputs()
    n, _a, h, _ = x.agent_history.shape
    g = torch.Generator().manual_seed(1)
    padded = StepInputs(
        agent_history=torch.cat([x.agent_history, torch.randn(n, 1, h, 6, generator=g) * 50], 1),
        agent_history_valid=torch.cat([x.agent_history_valid, torch.zeros(n, 1, h, dtype=torch.bool)], 1),
        agent_type=torch.cat([x.agent_type, torch.full((n, 1), 2)], 1),
        agent_size=torch.cat([x.agent_size, torch.full((n, 1, 2), 7.0)], 1),
        agent_mask=torch.cat([x.agent_mask, torch.zeros(n, 1, dtype=torch.bool)], 1),
        lanes=torch.cat([x.lanes, torch.randn(n, 1, 5, 2, generator=g) * 50], 1),
        lane_attributes=torch.cat([x.lane_attributes, torch.ones(n, 1, 3)], 1),
        lane_valid=torch.cat([x.lane_valid, torch.zeros(n, 1, dtype=torch.bool)], 1),
        target_future=x.target_future,
        target_future_valid=x.target_future_valid,
    )
    with torch.no_grad():
        p, q = model(x), model(padded)
    for t, u in ((p.loc, q.loc), (p.scale, q.scale), (p.logits, q.logits)):
        assert torch.allclose(t, u, atol=1e-5), (t - u).abs().max()
    if name.startswith("laformer"):
        assert torch.allclose(model.loss(p, x)["total"], model.loss(q, padded)["total"], atol=1e-4)


@pytest.mark.parametrize("name", list(MODELS))
def test_overfits_one_tiny_batch(name: str) -> None:
    torch.manual_seed(0)
    model = MODELS[name]()
    x = make_inputs(n=2)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    history = []
    for _ in range(30):
        opt.zero_grad()
        loss = model.loss(model(x), x)["total"]
        loss.backward()
        assert all(torch.isfinite(q.grad).all() for q in model.parameters() if q.grad is not None)
        opt.step()
        history.append(loss.item())
    assert min(history[-5:]) < 0.7 * history[0], history


def test_refinement_and_latent_can_be_switched_off() -> None:
    model = LAformer(
        num_modes=2,
        future_len=6,
        history_len=4,
        hidden_dim=16,
        fusion_heads=4,
        lane_heads=4,
        latent_dim=0,
        refine=False,
    )
    x = make_inputs(f=6)
    p = model(x)
    assert torch.equal(p.loc, p.aux["stage1_loc"])
    assert set(model.loss(p, x)) == {"reg", "cls", "lane", "total"}


def test_wrong_history_length_is_a_named_error() -> None:
    with pytest.raises(PredictorInputError, match="history_len=4"):
        tiny_laformer()(make_inputs(h=7))


def test_heads_not_dividing_hidden_is_a_named_error() -> None:
    with pytest.raises(PredictorConfigError, match="model.hidden_dim"):
        LAformer(num_modes=2, future_len=6, history_len=4, hidden_dim=20, fusion_heads=8, lane_heads=4)


def test_fully_masked_attention_row_is_zero_and_finite() -> None:
    att = MaskedMultiheadAttention(8, 2)
    q, k = torch.randn(2, 3, 8), torch.randn(2, 4, 8)
    valid = torch.tensor([[True, False, True, False], [False] * 4])
    out = att(q, k, valid)
    assert torch.isfinite(out).all() and (out[1] == 0).all() and (out[0] != 0).any()
    # padded keys carry no weight: changing them changes nothing
    k2 = k.clone()
    k2[0, 1] += 100.0
    assert torch.allclose(att(q, k2, valid)[0], out[0], atol=1e-6)


def test_single_key_shortcut_equals_general_attention() -> None:
    att = MaskedMultiheadAttention(8, 2)
    q, k = torch.randn(3, 5, 8), torch.randn(3, 1, 8)
    valid = torch.tensor([[True], [False], [True]])
    fast = att(q, k, valid)
    att.dropout = 1e-12  # forces the general path (training with attention dropout), numerically no dropout
    slow = att.train()(q, k, valid)
    assert torch.allclose(fast, slow, atol=1e-6) and (fast[1] == 0).all()


# -- loss pieces -------------------------------------------------------------------------------------------------
def test_laplace_nll_matches_torch_distribution() -> None:
    loc, scale, y = torch.randn(5, 2), torch.rand(5, 2) + 0.1, torch.randn(5, 2)
    ref = -torch.distributions.Laplace(loc, scale).log_prob(y)
    assert torch.allclose(L.laplace_nll(loc, scale, y), ref, atol=1e-6)
    # the floor acts on the value only: the gradient w.r.t. a tiny scale is still the unclamped one
    s = torch.tensor([1e-9], requires_grad=True)
    L.laplace_nll(torch.zeros(1), s, torch.zeros(1)).sum().backward()
    assert torch.isclose(s.grad, torch.tensor([1.0 / 1e-6]), rtol=1e-4)


def test_soft_target_ce_matches_functional_cross_entropy() -> None:
    logits, target = torch.randn(4, 6), torch.softmax(torch.randn(4, 6), -1)
    assert torch.allclose(
        L.soft_target_cross_entropy(logits, target), F.cross_entropy(logits, target, reduction="none")
    )


def test_best_mode_and_soft_targets_respect_validity() -> None:
    gt = torch.zeros(1, 3, 2)
    loc = torch.zeros(1, 2, 3, 2)
    loc[0, 0, 2] = 100.0  # mode 0 is far off only at the last step
    loc[0, 1] += 1.0  # mode 1 is 1.41 m off everywhere
    valid = torch.tensor([[True, True, True]])
    assert L.best_mode(L.mode_l2(loc, gt, valid)).item() == 1
    valid_first = torch.tensor([[True, True, False]])
    assert L.best_mode(L.mode_l2(loc, gt, valid_first)).item() == 0
    soft = L.soft_mode_targets(L.mode_l2(loc, gt, valid_first), 3)
    assert torch.allclose(soft.sum(-1), torch.ones(1)) and soft[0, 0] > soft[0, 1]


def test_nearest_lane_labels_use_distance_to_the_polyline() -> None:
    # lane 0: y = 0 from x = 0 to 10 (points 5 m apart: a point at x = 5 lies between points, on the polyline);
    # lane 1: y = 3; lane 2 (invalid): y = 0.1, nearer but padding.
    xs = torch.tensor([0.0, 10.0])
    lanes = torch.stack([torch.stack([xs, torch.full_like(xs, y)], -1) for y in (0.0, 3.0, 0.1)])[
        None
    ]  # (1, 3, 2, 2)
    valid = torch.tensor([[True, True, False]])
    target = torch.tensor([[[5.0, 0.4], [5.0, 2.0], [5.0, 10.0]]])
    labels, has_lane = L.nearest_lane_labels(target, lanes, valid)
    assert labels.tolist() == [[0, 1, 1]] and has_lane.tolist() == [True]
    d = L.point_to_polyline_distance(target, lanes)
    assert torch.allclose(d[0, 0], torch.tensor([0.4, 2.6, 0.3]), atol=1e-6)


def test_dense_lane_nll_sums_valid_steps_and_skips_samples_without_lanes() -> None:
    log_probs = torch.log(torch.tensor([[[0.5, 0.5], [0.25, 0.75]], [[0.5, 0.5], [0.5, 0.5]]]))
    labels = torch.tensor([[0, 1], [0, 0]])
    valid = torch.tensor([[True, True], [True, True]])
    got = L.dense_lane_nll(log_probs, labels, valid, torch.tensor([True, False]))
    assert torch.isclose(got, -(torch.log(torch.tensor(0.5)) + torch.log(torch.tensor(0.75))))
    none = L.dense_lane_nll(log_probs, labels, valid, torch.tensor([False, False]))
    assert none.item() == 0.0


def test_heading_loss_is_minus_one_for_aligned_prediction() -> None:
    gt = torch.tensor([[[1.0, 0.0], [2.0, 1.0]]])
    valid = torch.ones(1, 2, dtype=torch.bool)
    assert torch.isclose(L.heading_loss(gt * 3, gt, torch.zeros(1, 2), valid), torch.tensor([-1.0]))
    assert torch.isclose(L.heading_loss(-gt, gt, torch.zeros(1, 2), valid), torch.tensor([1.0]))


# -- configs -----------------------------------------------------------------------------------------------------
@pytest.fixture
def model_cfg():
    """Compose conf/model/<name>.yaml against the schemas, inside a minimal spine with K and data.{future,history}."""
    cs = ConfigStore.instance()
    cs.store(group="schema/model", name="laformer", node=LAFORMER_CONFIG)
    cs.store(group="schema/model", name="gru", node=GRU_CONFIG)
    cs.store(
        name="_test_models_spine",
        node={"defaults": [{"model": "gru"}, "_self_"], "K": 5, "data": {"future": 12, "history": 4}},
    )

    def get(name: str, *overrides: str):
        with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
            return compose(config_name="_test_models_spine", overrides=[f"model={name}", *overrides])

    return get


@pytest.mark.parametrize(
    "name,overrides,expected_params",
    [
        # equal to the official checkpoints' shapes minus their never-called layers and with our smaller input
        # vectors (see the report): nuScenes K=5 official 482,003 total; Argoverse derived 2,595,621 total.
        ("laformer_nuscenes", [], 454_099),
        ("laformer_argoverse", ["K=6", "data.future=30", "data.history=20"], 2_490_661),
        ("gru", [], None),
    ],
)
def test_yaml_presets_compose_and_instantiate(model_cfg, name, overrides, expected_params) -> None:
    cfg = model_cfg(name, *overrides)
    model = instantiate(cfg.model)
    assert model.num_modes == cfg.K and model.future_len == cfg.data.future
    if expected_params is not None:
        assert count_parameters(model) == expected_params
    x = make_inputs(n=1, h=cfg.data.history + 1, f=cfg.data.future)
    with torch.no_grad():
        assert_finite_prediction(model.eval()(x), 1, cfg.K, cfg.data.future)


def test_yaml_typo_fails_against_schema(model_cfg) -> None:
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException):
        model_cfg("laformer_nuscenes", "model.hiden_dim=3")
