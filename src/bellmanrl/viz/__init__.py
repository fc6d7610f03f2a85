"""Figures: value heatmaps with policy arrows, v_k small multiples, residual curves (Agg, never a window)."""

from bellmanrl.viz.grid import plot_residuals, plot_value_grid, plot_value_sequence, save_figure

__all__ = ["plot_residuals", "plot_value_grid", "plot_value_sequence", "save_figure"]
