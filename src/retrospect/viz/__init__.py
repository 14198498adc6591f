"""Figures of rollouts and predictions (matplotlib, no pyplot, Agg canvas)."""

from retrospect.viz.plots import PlotInputError, plot_predictions, plot_rollout

__all__ = ["PlotInputError", "plot_predictions", "plot_rollout"]
