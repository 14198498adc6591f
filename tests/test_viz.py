"""Rollout and prediction figures on a hand-built RolloutBatch."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from retrospect.data.batch import RolloutBatch, collate_rollouts
from retrospect.data.rollout import RolloutSample, RolloutSpec
from retrospect.viz import PlotInputError, plot_predictions, plot_rollout

SPEC = RolloutSpec(history=4, future=6, steps=3, stride=1, max_agents=4, max_lanes=6, lane_points=5)
K = 3


def make_sample(num_agents: int, source_id: str) -> RolloutSample:
    """Target driving along +x on a gentle curve, a leader in the next lane, and (if 3 agents) a sizeless agent
    that vanishes before the last rollout step's current time."""
    w = SPEC.window  # 4 + 2 + 1 + 6 = 13
    t = (
        np.arange(w, dtype=np.float64) - SPEC.history
    )  # 0 at step 0's current time: the rollout frame's origin
    tracks = np.zeros((num_agents, w, 5))
    tracks[0, :, 0], tracks[0, :, 1] = t, 0.03 * t**2
    tracks[0, :, 2] = np.arctan2(0.06 * t, 1.0)
    tracks[0, :, 3], tracks[0, :, 4] = 2.0, 0.12 * t
    tracks[1, :, 0], tracks[1, :, 1] = 8.0 + 1.2 * t, 3.5
    tracks[1, :, 3] = 2.4
    valid = np.ones((num_agents, w), bool)
    if num_agents == 3:
        tracks[2, :, 0], tracks[2, :, 1] = -6.0 + 0.5 * t, -3.5
        valid[2, SPEC.current_index(2) :] = False  # gone at step 2's current time
        valid[2, 1] = False  # a gap inside the history
        tracks[2, ~valid[2]] = 0.0
    sizes = np.array([[4.5, 1.9], [4.8, 2.0], [0.0, 0.0]][:num_agents], np.float32)

    # Two straight lanes (y = 0 and y = 3.5), each cut into 4 segments of 5 points 2 m apart from x = -10.
    xs = -10.0 + 2.0 * np.arange(17)
    segs = []
    for y in (0.0, 3.5):
        line = np.stack([xs, np.full_like(xs, y)], -1)
        segs += [line[i * 4 : i * 4 + 5] for i in range(4)]
    segments = np.stack(segs).astype(np.float32)  # (8, 5, 2)
    step_segments = np.full((SPEC.steps, SPEC.max_lanes), -1, np.int32)
    for r in range(SPEC.steps):
        chosen = [1, 5, 2, 6, 0] if r < 2 else [2, 6, 1, 5]  # fewer lanes at the last step
        step_segments[r, : len(chosen)] = chosen
    cur = [SPEC.current_index(r) for r in range(SPEC.steps)]
    return RolloutSample(
        source_id=source_id,
        tracks=tracks.astype(np.float32),
        valid=valid,
        sizes=sizes,
        types=np.zeros(num_agents, np.int8),
        segments=segments,
        segment_attributes=np.zeros((len(segments), 3), np.float32),
        step_segments=step_segments,
        poses=tracks[0, cur, :3].astype(np.float32),
        origin=np.array([350.0, -20.0, 0.4]),
    )


@pytest.fixture()
def batch() -> RolloutBatch:
    # Two scenarios with different agent counts, so scenario 1 has a padded (masked) agent slot.
    return collate_rollouts([make_sample(3, "a"), make_sample(2, "b")], SPEC).validate()


@pytest.fixture()
def predictions(batch: RolloutBatch) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    offsets = torch.tensor([0.0, 1.5, -1.5])[None, None, :, None, None]
    lateral = (
        offsets * torch.linspace(0, 1, batch.future_len)[None, None, None, :, None] * torch.tensor([0.0, 1.0])
    )
    pred = (
        batch.target_future[:, :, None]
        + lateral
        + 0.1 * torch.randn(2, 3, K, batch.future_len, 2, generator=g)
    )
    probs = torch.tensor([0.6, 0.3, 0.1]).expand(2, 3, K).contiguous()
    return pred, probs


def gids(fig: Figure, step_panel: int, gid: str) -> list:
    ax = fig.axes[step_panel]
    return [a for a in [*ax.lines, *ax.patches, *ax.collections] if a.get_gid() == gid]


def save(fig: Figure, path) -> int:
    fig.savefig(path, dpi=60)
    assert path.exists()
    return path.stat().st_size


def test_plot_rollout(batch: RolloutBatch, tmp_path) -> None:
    fig = plot_rollout(batch, scenario=0)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == SPEC.steps
    assert [ax.get_title() for ax in fig.axes] == ["step 0", "step 1", "step 2"]
    assert fig.axes[0].get_xlabel() == "x [m]" and fig.axes[0].get_aspect() == 1.0
    # Boxes: target + leader + the sizeless agent (a dot) at steps 0 and 1; agent 2 has gone by step 2.
    assert [len(gids(fig, r, "agent_box")) for r in range(3)] == [3, 3, 2]
    assert sum(isinstance(a, Polygon) for a in gids(fig, 0, "agent_box")) == 2  # the sizeless one is a dot
    # Lane segments drawn: only lane_valid ones (5, 5, 4).
    assert [len(gids(fig, r, "lane")[0].get_segments()) for r in range(3)] == [5, 5, 4]
    # The target's history is drawn in the step's frame: it ends at the origin.
    hist = gids(fig, 1, "target_history")[0].get_xydata()
    np.testing.assert_allclose(hist[-1], [0.0, 0.0], atol=1e-5)
    # The gap in agent 2's history breaks its line (NaN) rather than bridging it.
    assert np.isnan(gids(fig, 0, "agent_history")[1].get_xydata()).any()
    assert save(fig, tmp_path / "rollout.png") > 10_000


def test_plot_rollout_subset_and_padded_scenario(batch: RolloutBatch, tmp_path) -> None:
    fig = plot_rollout(batch, scenario=1, steps=[0, 2])
    assert len(fig.axes) == 2
    assert [ax.get_title() for ax in fig.axes] == ["step 0", "step 2"]
    # Scenario 1 has 2 real agents; the padded slot is never drawn.
    assert len(gids(fig, 0, "agent_box")) == 2
    assert save(fig, tmp_path / "subset.png") > 5_000


def test_plot_predictions(batch: RolloutBatch, predictions, tmp_path) -> None:
    pred, probs = predictions
    f = batch.future_len
    # Step 0 has an empty buffer; step r holds r past predictions, measured up to different lengths.
    buffer = [None]
    for r in range(1, SPEC.steps):
        pts = batch.target_future[0, r, None].expand(r, f, 2) + torch.tensor([0.5, -0.5])
        measured = torch.arange(f)[None] < torch.tensor([2 * (b + 1) for b in range(r)])[:, None]
        buffer.append((pts, measured))
    fig = plot_predictions(batch, pred, probs, scenario=0, buffer_errors=buffer)
    assert len(fig.axes) == SPEC.steps
    assert [ax.get_title() for ax in fig.axes] == ["step 0", "step 1", "step 2"]
    for r in range(SPEC.steps):
        lines = gids(fig, r, "prediction")
        assert len(lines) == K
        # Alpha follows probability (drawn least likely first), the most likely mode fully opaque.
        assert [round(line.get_alpha(), 3) for line in lines] == sorted(
            round(line.get_alpha(), 3) for line in lines
        )
        assert lines[-1].get_alpha() == pytest.approx(1.0)
        assert len(gids(fig, r, "buffer")) == r
    # Only measured buffer points are drawn.
    drawn = gids(fig, 2, "buffer")[0].get_xydata()
    assert np.isfinite(drawn).all(1).sum() == 2
    np.testing.assert_allclose(
        gids(fig, 1, "target_future")[0].get_xydata()[1:], batch.target_future[0, 1].numpy()
    )
    assert save(fig, tmp_path / "predictions.png") > 10_000

    # Without a buffer, and for a subset of steps.
    fig2 = plot_predictions(batch, pred, probs, scenario=1, steps=[1])
    assert len(fig2.axes) == 1 and fig2.axes[0].get_title() == "step 1"
    assert not gids(fig2, 0, "buffer")
    assert save(fig2, tmp_path / "predictions_step1.png") > 5_000


def test_bad_arguments_raise(batch: RolloutBatch, predictions) -> None:
    pred, probs = predictions
    with pytest.raises(PlotInputError, match="scenario 2 outside 0..1"):
        plot_rollout(batch, scenario=2)
    with pytest.raises(PlotInputError, match="steps \\[3\\] must be"):
        plot_rollout(batch, steps=[3])
    with pytest.raises(PlotInputError, match="pred_loc has shape"):
        plot_predictions(batch, pred[:, :2], probs)
    with pytest.raises(PlotInputError, match="probs has shape"):
        plot_predictions(batch, pred, probs[..., :2])
    with pytest.raises(PlotInputError, match="one per rollout step \\(3\\)"):
        plot_predictions(batch, pred, probs, buffer_errors=[None])
    bad = [None, (torch.zeros(1, 6, 2), torch.ones(1, 5, dtype=torch.bool)), None]
    with pytest.raises(PlotInputError, match="buffer_errors\\[1\\]"):
        plot_predictions(batch, pred, probs, buffer_errors=bad)
