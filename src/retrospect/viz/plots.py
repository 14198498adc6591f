"""Figures of rollouts and predictions on the lane map, one panel per rollout step in that step's own frame.

Every function returns a ``matplotlib.figure.Figure`` built without pyplot (no global figure registry, no GUI
backend; an Agg canvas is attached), so it is safe in training processes and DataLoader workers. Save it with
``fig.savefig(path)`` or log it with ``SummaryWriter.add_figure``. Artists carry a ``gid`` (``"lane"``,
``"agent_history"``, ``"agent_box"``, ``"target_history"``, ``"target_future"``, ``"prediction"``, ``"buffer"``) so
tests and callers can find them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon

from retrospect.data.batch import RolloutBatch
from retrospect.errors import RetrospectError

LANE_COLOR = "0.6"
AGENT_COLOR = "tab:orange"
HISTORY_COLOR = "tab:blue"
FUTURE_COLOR = "tab:green"
PREDICTION_COLOR = "tab:purple"
BUFFER_COLOR = "tab:red"
PANEL_SIZE = 4.0  # inches per panel
MAX_COLUMNS = 4


class PlotInputError(RetrospectError, ValueError):
    """Arguments to a plotting function do not fit the batch (scenario or step out of range, wrong shapes)."""


def _np(t: torch.Tensor | np.ndarray) -> np.ndarray:
    if isinstance(t, torch.Tensor):
        t = t.detach().cpu()
        # numpy has no bfloat16; half-precision model outputs are widened for plotting.
        return (t.float() if t.dtype in (torch.bfloat16, torch.float16) else t).numpy()
    return np.asarray(t)


def _check_scenario(batch: RolloutBatch, scenario: int, where: str) -> None:
    if not 0 <= scenario < batch.num_scenarios:
        raise PlotInputError(
            f"{where}: scenario {scenario} outside 0..{batch.num_scenarios - 1} of this batch; pick an existing one"
        )


def _select_steps(batch: RolloutBatch, steps: Sequence[int] | None, where: str) -> list[int]:
    if steps is None:
        return list(range(batch.num_steps))
    chosen = [int(r) for r in steps]
    bad = [r for r in chosen if not 0 <= r < batch.num_steps]
    if bad or not chosen:
        raise PlotInputError(
            f"{where}: steps {list(steps)} must be a non-empty list within 0..{batch.num_steps - 1} (bad: {bad})"
        )
    return chosen


def _figure(n: int) -> tuple[Figure, list[Axes]]:
    """A figure with exactly ``n`` panels on a grid of at most ``MAX_COLUMNS`` columns."""
    cols = min(n, MAX_COLUMNS)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(PANEL_SIZE * cols, PANEL_SIZE * rows), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in grid[n:]:  # unused cells of the last row
        ax.remove()
    return fig, list(grid[:n])


def _broken_line(xy: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Points (T, 2) with NaN at invalid steps, so a plotted line breaks at gaps instead of bridging them."""
    out = xy.astype(np.float64, copy=True)
    out[~valid] = np.nan
    return out


def _box(center: np.ndarray, yaw: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) of an oriented box."""
    c, s = math.cos(yaw), math.sin(yaw)
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], np.float64) * [length / 2, width / 2]
    return center + half @ np.array([[c, s], [-s, c]])


def _draw_lanes(ax: Axes, lanes: np.ndarray, lane_valid: np.ndarray) -> None:
    segs = lanes[lane_valid]
    if len(segs):
        ax.add_collection(LineCollection(list(segs), colors=LANE_COLOR, linewidths=0.8, zorder=1, gid="lane"))


def _draw_agents(
    ax: Axes, hist: np.ndarray, hist_valid: np.ndarray, mask: np.ndarray, size: np.ndarray, target_too: bool
) -> None:
    """Histories as thin lines and current poses as oriented boxes, for real agents valid at the current step.

    An agent whose size is unknown (length or width <= 0) is drawn as a dot instead of a box.
    """
    for a in range(hist.shape[0]):
        if not mask[a] or (a == 0 and not target_too):
            continue
        color = HISTORY_COLOR if a == 0 else AGENT_COLOR
        if a != 0 and hist_valid[a].any():
            ax.plot(
                *_broken_line(hist[a, :, :2], hist_valid[a]).T,
                color=color,
                lw=0.7,
                zorder=2,
                gid="agent_history",
            )
        if not hist_valid[a, -1]:
            continue
        center, yaw = hist[a, -1, :2], math.atan2(hist[a, -1, 3], hist[a, -1, 2])
        length, width = float(size[a, 0]), float(size[a, 1])
        if length > 0 and width > 0:
            ax.add_patch(
                Polygon(
                    _box(center, yaw, length, width),
                    closed=True,
                    facecolor=color,
                    alpha=0.5,
                    edgecolor=color,
                    lw=0.8,
                    zorder=3,
                    gid="agent_box",
                )
            )
        else:
            ax.plot(*center, "o", color=color, ms=3, zorder=3, gid="agent_box")


def _draw_target(
    ax: Axes, hist: np.ndarray, hist_valid: np.ndarray, fut: np.ndarray, fut_valid: np.ndarray
) -> None:
    ax.plot(
        *_broken_line(hist[:, :2], hist_valid).T, color=HISTORY_COLOR, lw=1.6, zorder=4, gid="target_history"
    )
    # The future starts from the current position so the two lines join.
    start = hist[-1:, :2] if hist_valid[-1] else np.full((1, 2), np.nan)
    future = np.concatenate([start, _broken_line(fut, fut_valid)])
    ax.plot(*future.T, color=FUTURE_COLOR, lw=1.6, zorder=4, gid="target_future")


def _finish(ax: Axes, step: int) -> None:
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_title(f"step {step}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3, alpha=0.5)


def _legend(ax: Axes, extra: list[tuple[str, str]]) -> None:
    entries = [
        ("lanes", LANE_COLOR),
        ("target history", HISTORY_COLOR),
        ("ground truth", FUTURE_COLOR),
        *extra,
    ]
    handles = [Line2D([], [], color=c, label=label) for label, c in entries]
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.7)


def plot_rollout(batch: RolloutBatch, scenario: int = 0, steps: Sequence[int] | None = None) -> Figure:
    """One panel per rollout step (all, or ``steps``) of one scenario, each in that step's target-centric frame.

    Draws the step's lane segments (``lane_valid`` only), the other agents' histories and current boxes
    (``agent_mask`` and valid at the current point only; box from ``agent_size`` and the current heading), the
    target's history (blue, with its box) and its ground-truth future (green).
    """
    where = "plot_rollout"
    _check_scenario(batch, scenario, where)
    chosen = _select_steps(batch, steps, where)
    fig, axes = _figure(len(chosen))
    s = scenario
    mask, size = _np(batch.agent_mask[s]), _np(batch.agent_size[s])
    for ax, r in zip(axes, chosen):
        hist, hist_valid = _np(batch.agent_history[s, r]), _np(batch.agent_history_valid[s, r])
        _draw_lanes(ax, _np(batch.lanes[s, r]), _np(batch.lane_valid[s, r]))
        _draw_agents(ax, hist, hist_valid, mask, size, target_too=True)
        _draw_target(
            ax, hist[0], hist_valid[0], _np(batch.target_future[s, r]), _np(batch.target_future_valid[s, r])
        )
        _finish(ax, r)
    _legend(axes[0], [("other agents", AGENT_COLOR)])
    return fig


def _check_buffer(buffer_errors: Sequence, num_steps: int, where: str) -> None:
    if len(buffer_errors) != num_steps:
        raise PlotInputError(
            f"{where}: buffer_errors has {len(buffer_errors)} entries, expected one per rollout step ({num_steps}); "
            "use None for steps with an empty buffer"
        )
    for r, entry in enumerate(buffer_errors):
        if entry is None:
            continue
        if not isinstance(entry, (tuple, list)) or len(entry) != 2:
            raise PlotInputError(
                f"{where}: buffer_errors[{r}] must be (points (B, F, 2), mask (B, F)) or None"
            )
        pts, measured = _np(entry[0]), _np(entry[1])
        if pts.ndim != 3 or pts.shape[-1] != 2 or measured.shape != pts.shape[:2] or measured.dtype != bool:
            raise PlotInputError(
                f"{where}: buffer_errors[{r}] has points {pts.shape} and mask {measured.shape} {measured.dtype}; "
                "expected (B, F, 2) and (B, F) bool"
            )


def plot_predictions(
    batch: RolloutBatch,
    pred_loc: torch.Tensor,
    probs: torch.Tensor,
    scenario: int = 0,
    buffer_errors: Sequence | None = None,
    steps: Sequence[int] | None = None,
) -> Figure:
    """Per rollout step: lanes, target history, ground truth and the K predicted modes (alpha by probability).

    pred_loc (S, R, K, F, 2) and probs (S, R, K) in each step's frame, as the predictor returns them reshaped.
    buffer_errors (optional): one entry per rollout step r (all R of them, whatever ``steps`` selects), each None or
    ``(points (B, F, 2), measured (B, F) bool)``: the error buffer's past predictions of this scenario already
    transformed into step r's frame; only measured points are drawn, as faint red lines.
    """
    where = "plot_predictions"
    _check_scenario(batch, scenario, where)
    chosen = _select_steps(batch, steps, where)
    s_n, r_n, f = batch.num_scenarios, batch.num_steps, batch.future_len
    if pred_loc.ndim != 5 or tuple(pred_loc.shape[:2]) != (s_n, r_n) or tuple(pred_loc.shape[3:]) != (f, 2):
        raise PlotInputError(
            f"{where}: pred_loc has shape {tuple(pred_loc.shape)}, expected ({s_n}, {r_n}, K, {f}, 2)"
        )
    k = pred_loc.shape[2]
    if tuple(probs.shape) != (s_n, r_n, k):
        raise PlotInputError(f"{where}: probs has shape {tuple(probs.shape)}, expected ({s_n}, {r_n}, {k})")
    if buffer_errors is not None:
        _check_buffer(buffer_errors, r_n, where)

    fig, axes = _figure(len(chosen))
    s = scenario
    loc, p = _np(pred_loc[s]), _np(probs[s]).astype(np.float64)
    for ax, r in zip(axes, chosen):
        hist, hist_valid = _np(batch.agent_history[s, r, 0]), _np(batch.agent_history_valid[s, r, 0])
        _draw_lanes(ax, _np(batch.lanes[s, r]), _np(batch.lane_valid[s, r]))
        if buffer_errors is not None and buffer_errors[r] is not None:
            pts, measured = _np(buffer_errors[r][0]), _np(buffer_errors[r][1])
            for b in range(pts.shape[0]):
                if measured[b].any():
                    ax.plot(
                        *_broken_line(pts[b], measured[b]).T,
                        color=BUFFER_COLOR,
                        lw=0.8,
                        alpha=0.35,
                        zorder=2,
                        gid="buffer",
                    )
        _draw_target(
            ax, hist, hist_valid, _np(batch.target_future[s, r]), _np(batch.target_future_valid[s, r])
        )
        # Alpha relative to the most likely mode, floored so unlikely modes stay visible.
        alpha = 0.15 + 0.85 * p[r] / max(float(p[r].max()), 1e-12)
        origin = hist[-1:, :2] if hist_valid[-1] else np.zeros((1, 2))
        for m in np.argsort(p[r]):  # most likely drawn last, on top
            line = np.concatenate([origin, loc[r, m]])
            ax.plot(
                *line.T, color=PREDICTION_COLOR, lw=1.2, alpha=float(alpha[m]), zorder=5, gid="prediction"
            )
            ax.plot(
                *loc[r, m, -1],
                "o",
                color=PREDICTION_COLOR,
                ms=3,
                alpha=float(alpha[m]),
                zorder=5,
                gid="prediction_end",
            )
        _finish(ax, r)
    extra = [("prediction", PREDICTION_COLOR)] + ([("error buffer", BUFFER_COLOR)] if buffer_errors else [])
    _legend(axes[0], extra)
    return fig
