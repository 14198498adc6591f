"""Displacement metrics against the official nuScenes devkit and av2 implementations, and their accumulation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from retrospect.metrics.displacement import (
    MetricInputError,
    RolloutDisplacementMetrics,
    displacement_errors,
)

N, MODES, F = 64, 6, 12


def import_nuscenes_metrics():
    """``nuscenes.eval.prediction.metrics`` imports ``map_api``, which calls ``plt.style.use('seaborn-whitegrid')``,
    a style renamed ``seaborn-v0_8-whitegrid`` in matplotlib 3.6; alias it so the import works, and keep the style
    change from leaking into other tests."""
    import matplotlib
    import matplotlib.style

    lib = matplotlib.style.library
    if "seaborn-whitegrid" not in lib and "seaborn-v0_8-whitegrid" in lib:
        lib["seaborn-whitegrid"] = lib["seaborn-v0_8-whitegrid"]
    with matplotlib.rc_context():
        return pytest.importorskip(
            "nuscenes.eval.prediction.metrics", reason="nuscenes-devkit is not installed"
        )


def random_case(
    seed: int, n: int = N, modes: int = MODES, f: int = F, mask: str = "full", spread: float = 1.5
):
    """Random-walk ground truth and predictions scattered around it; ``spread`` (m) sets how often they miss at 2 m."""
    g = torch.Generator().manual_seed(seed)
    gt = torch.cumsum(torch.randn(n, f, 2, generator=g, dtype=torch.float64), dim=1)
    pred = (
        gt[:, None]
        + spread * torch.cumsum(torch.randn(n, modes, f, 2, generator=g, dtype=torch.float64), dim=2) / 3
    )
    probs = torch.softmax(torch.randn(n, modes, generator=g, dtype=torch.float64), -1)
    if mask == "full":
        valid = torch.ones(n, f, dtype=torch.bool)
    elif mask == "suffix":  # the track ends early (the usual case at the end of a recording)
        length = torch.randint(1, f + 1, (n,), generator=g)
        valid = torch.arange(f)[None] < length[:, None]
    else:  # arbitrary gaps, at least one valid step per sample
        valid = torch.rand(n, f, generator=g) < 0.6
        valid[torch.arange(n), torch.randint(0, f, (n,), generator=g)] = True
    return pred, gt, valid, probs


# ----------------------------------------------------------------------------------------------- official devkits


@pytest.mark.parametrize("mask", ["full", "suffix", "gaps"])
@pytest.mark.parametrize("k", [1, 3, 6])
def test_matches_nuscenes_devkit(mask: str, k: int) -> None:
    nm = import_nuscenes_metrics()
    # More modes need a wider spread to keep misses and hits both common.
    pred, gt, valid, probs = random_case(seed=10 + k, mask=mask, spread=1.5 if k == 1 else 2.2)
    ours = displacement_errors(
        pred.float(), gt.float(), valid, probs.float(), k, min_criterion="ADE", miss_criterion="MAXDE"
    )
    ref_ade, ref_fde, ref_miss = [], [], []
    for i in range(N):
        # The devkit has no mask: score the valid steps only, which is the definition we implement.
        v = valid[i].numpy()
        p, y, pr = pred[i].numpy()[:, v], gt[i].numpy()[v], probs[i].numpy()
        stacked = nm.stack_ground_truth(y, MODES)
        # The devkit returns the running min over modes sorted by probability; column k-1 is top-k.
        ref_ade.append(nm.min_ade_k(p, stacked, pr)[0, k - 1])
        ref_fde.append(nm.min_fde_k(p, stacked, pr)[0, k - 1])
        ref_miss.append(nm.miss_rate_top_k(p, stacked, pr, 2.0)[0, k - 1])
    np.testing.assert_allclose(ours.min_ade.numpy(), ref_ade, atol=1e-5, rtol=0)
    np.testing.assert_allclose(ours.min_fde.numpy(), ref_fde, atol=1e-5, rtol=0)
    np.testing.assert_array_equal(ours.miss.numpy(), np.asarray(ref_miss, bool))
    assert 0.1 < np.mean(ref_miss) < 0.9, np.mean(ref_miss)  # the case exercises both outcomes
    assert ours.num_excluded == 0


@pytest.mark.parametrize("mask", ["full", "suffix", "gaps"])
@pytest.mark.parametrize("k", [1, 6])
def test_matches_av2(mask: str, k: int) -> None:
    am = pytest.importorskip("av2.datasets.motion_forecasting.eval.metrics", reason="av2 is not installed")
    pred, gt, valid, _ = random_case(seed=20 + k, mask=mask, spread=1.5 if k == 1 else 3.5)
    ours = displacement_errors(
        pred.float(), gt.float(), valid, None, k, min_criterion="FDE", miss_criterion="FDE"
    )
    ref_ade, ref_fde, ref_miss = [], [], []
    for i in range(N):
        v = valid[i].numpy()
        p, y = pred[i, :k].numpy()[:, v], gt[i].numpy()[v]  # argoverse scores the first k modes as given
        fde = am.compute_fde(p, y)
        best = int(np.argmin(fde))
        ref_fde.append(fde[best])
        ref_ade.append(am.compute_ade(p, y)[best])
        ref_miss.append(am.compute_is_missed_prediction(p, y, 2.0)[best])
    np.testing.assert_allclose(ours.min_ade.numpy(), ref_ade, atol=1e-5, rtol=0)
    np.testing.assert_allclose(ours.min_fde.numpy(), ref_fde, atol=1e-5, rtol=0)
    np.testing.assert_array_equal(ours.miss.numpy(), np.asarray(ref_miss, bool))
    assert 0.1 < np.mean(ref_miss) < 0.9, np.mean(ref_miss)


def test_top_k_by_probability_with_fde_criterion() -> None:
    """With probabilities, the Argoverse-style selection runs over the k most likely modes."""
    am = pytest.importorskip("av2.datasets.motion_forecasting.eval.metrics", reason="av2 is not installed")
    pred, gt, valid, probs = random_case(seed=3)
    k = 2
    ours = displacement_errors(pred, gt, valid, probs, k, min_criterion="FDE", miss_criterion="FDE")
    for i in range(N):
        top = np.argsort(-probs[i].numpy())[:k]
        p, y = pred[i].numpy()[top], gt[i].numpy()
        best = int(np.argmin(am.compute_fde(p, y)))
        assert ours.min_ade[i].item() == pytest.approx(am.compute_ade(p, y)[best], abs=1e-9)


# ----------------------------------------------------------------------------------------------- conventions


def test_hand_computed_example() -> None:
    """Two modes where the min-ADE and min-FDE modes differ, so the two conventions give different minADE."""
    gt = torch.tensor([[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]])
    # mode 0: 1 m off at every step (ADE 1, FDE 1, max 1); mode 1: exact, then 2.5 m off at the end
    # (ADE 2.5/3, FDE 2.5, max 2.5).
    pred = torch.stack([gt[0] + torch.tensor([0.0, 1.0]), gt[0] + torch.tensor([[0, 0], [0, 0], [0, 2.5]])])[
        None
    ]
    valid = torch.ones(1, 3, dtype=torch.bool)
    by_ade = displacement_errors(pred, gt, valid, None, 2, "ADE", "MAXDE")
    by_fde = displacement_errors(pred, gt, valid, None, 2, "FDE", "FDE")
    assert by_ade.min_ade.item() == pytest.approx(2.5 / 3)
    assert by_ade.min_fde.item() == pytest.approx(1.0)
    assert by_fde.min_ade.item() == pytest.approx(1.0)  # the ADE of the min-FDE mode (mode 0)
    assert by_fde.min_fde.item() == pytest.approx(1.0)
    assert not by_ade.miss.item() and not by_fde.miss.item()
    # A 1.0 m threshold: every mode reaches >= 1 m somewhere (MAXDE miss) but the best FDE is not > 1 m.
    assert displacement_errors(pred, gt, valid, None, 2, "ADE", "MAXDE", miss_threshold=1.0).miss.item()
    assert not displacement_errors(pred, gt, valid, None, 2, "FDE", "FDE", miss_threshold=1.0).miss.item()
    # k=1 with probabilities favouring mode 1 scores mode 1 only.
    one = displacement_errors(pred, gt, valid, torch.tensor([[0.2, 0.8]]), 1, "ADE", "FDE")
    assert one.min_fde.item() == pytest.approx(2.5) and one.miss.item()


def test_criteria_relations() -> None:
    pred, gt, valid, probs = random_case(seed=5, mask="gaps")
    a = displacement_errors(pred, gt, valid, probs, 6, "ADE", "FDE")
    f = displacement_errors(pred, gt, valid, probs, 6, "FDE", "FDE")
    torch.testing.assert_close(a.min_fde, f.min_fde)
    assert (a.min_ade <= f.min_ade + 1e-12).all() and (a.min_ade < f.min_ade - 1e-6).any()
    # More modes can only help.
    k3 = displacement_errors(pred, gt, valid, probs, 3, "ADE", "MAXDE")
    k6 = displacement_errors(pred, gt, valid, probs, 6, "ADE", "MAXDE")
    assert (
        (k6.min_ade <= k3.min_ade).all() and (k6.min_fde <= k3.min_fde).all() and (k6.miss <= k3.miss).all()
    )


def test_masked_steps_ignore_their_values() -> None:
    """Whatever sits at invalid steps (NaN ground truth, wild predictions) does not change any number."""
    pred, gt, valid, probs = random_case(seed=7, mask="gaps")
    ref = displacement_errors(pred, gt, valid, probs, 3, "ADE", "MAXDE")
    gt2, pred2 = gt.clone(), pred.clone()
    gt2[~valid] = float("nan")
    pred2.permute(0, 2, 1, 3)[~valid] = 1e6
    out = displacement_errors(pred2, gt2, valid, probs, 3, "ADE", "MAXDE")
    torch.testing.assert_close(out.min_ade, ref.min_ade)
    torch.testing.assert_close(out.min_fde, ref.min_fde)
    assert torch.equal(out.miss, ref.miss)


def test_fde_uses_last_valid_step() -> None:
    gt = torch.zeros(1, 4, 2)
    pred = torch.zeros(1, 1, 4, 2)
    pred[0, 0, 2] = torch.tensor([3.0, 4.0])  # 5 m off at step 2, the last valid one
    pred[0, 0, 3] = 100.0  # invalid step
    valid = torch.tensor([[True, False, True, False]])
    out = displacement_errors(pred, gt, valid, None, 1, "FDE", "FDE")
    assert out.min_fde.item() == pytest.approx(5.0)
    assert out.min_ade.item() == pytest.approx(2.5)  # (0 + 5) / 2 valid steps
    assert out.miss.item()


def test_samples_without_valid_steps_are_excluded_and_counted() -> None:
    pred, gt, valid, probs = random_case(seed=8, n=6)
    valid[[1, 4]] = False
    out = displacement_errors(pred, gt, valid, probs, 6)
    assert out.num_excluded == 2
    assert out.evaluated.tolist() == [True, False, True, True, False, True]
    assert torch.isnan(out.min_ade[[1, 4]]).all() and torch.isnan(out.min_fde[[1, 4]]).all()
    assert not out.miss[[1, 4]].any()
    assert torch.isfinite(out.min_ade[out.evaluated]).all()


# ----------------------------------------------------------------------------------------------- the Metric class


def rollout_case(seed: int, s: int = 10, r: int = 3, empty: tuple[int, ...] = (0, 7)):
    pred, gt, valid, probs = random_case(seed, n=s * r, mask="gaps")
    valid[list(empty)] = False  # samples (scenario-major flat index) without any valid step

    def unflat(t: torch.Tensor) -> torch.Tensor:  # (S*R, ...) -> (S, R, ...)
        return t.reshape(s, r, *t.shape[1:])

    return unflat(pred).float(), unflat(probs).float(), unflat(gt).float(), unflat(valid)


@pytest.mark.parametrize("min_criterion,miss_criterion", [("ADE", "MAXDE"), ("FDE", "FDE")])
def test_metric_matches_functional_per_step(min_criterion: str, miss_criterion: str) -> None:
    pred, probs, gt, valid = rollout_case(seed=11)
    s, r = valid.shape[:2]
    metric = RolloutDisplacementMetrics(r, 4, min_criterion, miss_criterion)
    metric.update(pred, probs, gt, valid)
    out = metric.compute()
    assert set(out) == {"minADE", "minFDE", "MR"} and all(v.shape == (r,) for v in out.values())
    for step in range(r):
        e = displacement_errors(
            pred[:, step], gt[:, step], valid[:, step], probs[:, step], 4, min_criterion, miss_criterion
        )
        m = e.evaluated
        assert out["minADE"][step].item() == pytest.approx(e.min_ade[m].double().mean().item(), abs=1e-6)
        assert out["minFDE"][step].item() == pytest.approx(e.min_fde[m].double().mean().item(), abs=1e-6)
        assert out["MR"][step].item() == pytest.approx(e.miss[m].double().mean().item(), abs=1e-12)
    # Flattened index 0 is (s=0, r=0) and 7 is (s=2, r=1): one exclusion at each of steps 0 and 1.
    assert metric.excluded.tolist() == [1, 1, 0]
    assert metric.count.tolist() == [s - 1, s - 1, s]


def test_metric_accumulation_equals_one_update() -> None:
    pred, probs, gt, valid = rollout_case(seed=12, s=12)
    whole = RolloutDisplacementMetrics(3, 6)
    whole.update(pred, probs, gt, valid)
    parts = RolloutDisplacementMetrics(3, 6)
    for sl in (slice(0, 5), slice(5, 6), slice(6, 12)):
        parts.update(pred[sl], probs[sl], gt[sl], valid[sl])
    a, b = whole.compute(), parts.compute()
    for name in a:
        torch.testing.assert_close(a[name], b[name], atol=1e-9, rtol=0)
    assert torch.equal(whole.count, parts.count) and torch.equal(whole.excluded, parts.excluded)
    # Sums and counts, not a mean of batch means: unequal batch sizes would make those differ.
    parts_means = [
        _one(pred[sl], probs[sl], gt[sl], valid[sl])["minADE"] for sl in (slice(0, 5), slice(5, 6))
    ]
    batch_means = torch.stack(parts_means + [_one(pred[6:], probs[6:], gt[6:], valid[6:])["minADE"]]).nanmean(
        0
    )
    assert not torch.allclose(batch_means, a["minADE"], atol=1e-4)


def _one(pred, probs, gt, valid, k: int = 6, **settings) -> dict[str, torch.Tensor]:
    """One fresh metric over the whole input."""
    m = RolloutDisplacementMetrics(pred.shape[1], k, **settings)
    m.update(pred, probs, gt, valid)
    return m.compute()


def test_metric_merge_state_like_ddp_sum() -> None:
    """Two replicas' states summed (what dist_reduce_fx="sum" does across processes) equal one metric on all data."""
    pred, probs, gt, valid = rollout_case(seed=13)
    whole = RolloutDisplacementMetrics(3, 2, "FDE", "FDE")
    whole.update(pred, probs, gt, valid)
    rank0, rank1 = (
        RolloutDisplacementMetrics(3, 2, "FDE", "FDE"),
        RolloutDisplacementMetrics(3, 2, "FDE", "FDE"),
    )
    rank0.update(pred[0::2], probs[0::2], gt[0::2], valid[0::2])
    rank1.update(pred[1::2], probs[1::2], gt[1::2], valid[1::2])
    rank0.merge_state(rank1)
    for name, value in whole.compute().items():
        torch.testing.assert_close(rank0.compute()[name], value, atol=1e-9, rtol=0)
    assert RolloutDisplacementMetrics.full_state_update is False
    assert RolloutDisplacementMetrics.higher_is_better is False


def test_metric_without_probs_and_reset() -> None:
    pred, probs, gt, valid = rollout_case(seed=14)
    m = RolloutDisplacementMetrics(3, 6)
    m.update(pred, None, gt, valid)  # k == modes: probabilities do not matter
    with_probs = _one(pred, probs, gt, valid)
    for name, value in m.compute().items():
        torch.testing.assert_close(value, with_probs[name])
    m.reset()
    assert int(m.count.sum()) == 0 and int(m.excluded.sum()) == 0


def test_metric_empty_step_is_nan_with_warning() -> None:
    pred, probs, gt, valid = rollout_case(seed=15, s=2, empty=(0,))
    valid[:, 2] = False
    m = RolloutDisplacementMetrics(3, 6)
    m.update(pred, probs, gt, valid)
    with pytest.warns(UserWarning, match="no evaluated sample at rollout steps \\[2\\]"):
        out = m.compute()
    assert torch.isnan(out["minADE"][2]) and torch.isfinite(out["minADE"][:2]).all()


# ----------------------------------------------------------------------------------------------- errors


def test_shape_errors_are_clear() -> None:
    pred, gt, valid, probs = random_case(seed=1, n=4)
    with pytest.raises(MetricInputError, match=r"gt has shape \(4, 11, 2\)"):
        displacement_errors(pred, gt[:, :-1], valid, probs, 6)
    with pytest.raises(MetricInputError, match="valid .* expected \\(4, 12\\) bool"):
        displacement_errors(pred, gt, valid.float(), probs, 6)
    with pytest.raises(MetricInputError, match="probs has shape"):
        displacement_errors(pred, gt, valid, probs[:, :5], 6)
    with pytest.raises(MetricInputError, match="pred has shape"):
        displacement_errors(pred[0], gt, valid, probs, 6)
    with pytest.raises(MetricInputError, match="k=7 but the prediction has only 6 modes"):
        displacement_errors(pred, gt, valid, probs, 7)
    with pytest.raises(ValueError, match="min_criterion must be one of"):  # MetricInputError is a ValueError
        displacement_errors(pred, gt, valid, probs, 6, min_criterion="minADE")  # type: ignore[arg-type]
    with pytest.raises(MetricInputError, match="miss_criterion"):
        RolloutDisplacementMetrics(3, 6, miss_criterion="MAX")  # type: ignore[arg-type]
    with pytest.raises(MetricInputError, match="num_steps"):
        RolloutDisplacementMetrics(0, 6)

    rp, rprobs, rgt, rvalid = rollout_case(seed=2, s=2, empty=())
    m = RolloutDisplacementMetrics(4, 6)
    with pytest.raises(MetricInputError, match="3 rollout steps but the metric was built with num_steps=4"):
        m.update(rp, rprobs, rgt, rvalid)
    m = RolloutDisplacementMetrics(3, 6)
    with pytest.raises(MetricInputError, match=r"valid has shape \(2, 3, 11\), expected \(2, 3, 12\)"):
        m.update(rp, rprobs, rgt, rvalid[..., :-1])
    with pytest.raises(MetricInputError, match=r"pred must be \(S, R, K, F, 2\)"):
        m.update(rp[0], rprobs, rgt, rvalid)


def _ddp_worker(rank: int, world: int, init_file: str, results: dict) -> None:
    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world)
    try:
        pred, probs, gt, valid = rollout_case(seed=16, s=9)
        m = RolloutDisplacementMetrics(3, 3, "ADE", "MAXDE")
        # Unequal shards (5 and 4 scenarios): a mean of per-process means would be wrong, sums are exact.
        sl = slice(0, 5) if rank == 0 else slice(5, 9)
        m.update(pred[sl], probs[sl], gt[sl], valid[sl])
        results[rank] = {k: v.tolist() for k, v in m.compute().items()}
    finally:
        dist.destroy_process_group()


def test_metric_two_process_ddp(tmp_path) -> None:
    """A real 2-process gloo group: every rank's compute() equals one metric over all the data."""
    import torch.multiprocessing as mp

    if not torch.distributed.is_available():
        pytest.skip("torch.distributed is not available in this build")
    with mp.Manager() as manager:
        results = manager.dict()
        mp.start_processes(
            _ddp_worker, args=(2, str(tmp_path / "init"), results), nprocs=2, start_method="spawn"
        )
        got = dict(results)
    pred, probs, gt, valid = rollout_case(seed=16, s=9)
    expected = _one(pred, probs, gt, valid, k=3, min_criterion="ADE", miss_criterion="MAXDE")
    for rank in (0, 1):
        for name, value in expected.items():
            np.testing.assert_allclose(got[rank][name], value.tolist(), atol=1e-9, rtol=0)
