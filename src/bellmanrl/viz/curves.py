"""Learning curves over seeds (mean and 95% interval) and value error against the exact answer.

Figures are built by :func:`bellmanrl.viz.figure.new_figure` (the Agg canvas, never a window).
The 95% interval of a mean over ``K`` seeds is :func:`bellmanrl.stats.mean_band` (Student's t
with ``K - 1`` degrees of freedom; with one seed there is no interval), clipped to the range
the plotted quantity can take.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from bellmanrl.stats import mean_band, moving_average
from bellmanrl.viz.figure import new_figure, save_figure


def plot_learning_curve(returns: np.ndarray, ax: Axes | None = None, label: str | None = None,
                        window: int | None = None, title: str | None = None, color: Any = None,
                        bounds: tuple[float | None, float | None] | None = None) -> Figure:
    """Per-episode return, mean over seeds with its 95% interval, smoothed by a moving average.

    ``returns`` is ``(seeds, episodes)``; ``window`` defaults to 1% of the episodes. The band
    is clipped to ``bounds`` (the range an episode's return can take), by default the range
    of the returns given: a mean of episodes cannot leave it (FrozenLake's 0/1 returns give
    a success rate, which stays in [0, 1]).
    """
    R = np.atleast_2d(np.asarray(returns, dtype=np.float64))
    E = R.shape[1]
    w = window if window is not None else max(1, E // 100)
    S = moving_average(R, w)
    low, high = bounds if bounds is not None else (float(np.min(R)), float(np.max(R)))
    m, lo, hi = mean_band(S, lower=low, upper=high)
    x = np.arange(S.shape[1]) + w
    fig = ax.figure if ax is not None else new_figure(6, 3.5)
    ax = ax if ax is not None else fig.add_subplot()
    line, = ax.plot(x, m, label=label, color=color, lw=1.4)
    ax.fill_between(x, lo, hi, alpha=0.25, color=line.get_color(), lw=0)
    ax.set_xlabel("episode")
    ax.set_ylabel(f"return (moving average of {w})" if w > 1 else "return")
    if R.shape[0] > 1:
        ax.text(0.01, 0.98, f"mean and 95% interval over {R.shape[0]} seeds", transform=ax.transAxes,
                va="top", fontsize=7, color="0.35")
    if title:
        ax.set_title(title, fontsize=9)
    if label:
        ax.legend(fontsize=8, loc="lower right")
    return fig


def plot_value_error(episodes: Sequence[int], errors: np.ndarray, ax: Axes | None = None, label: str | None = None,
                     title: str | None = None, ylabel: str = "||V - V*||_inf", log: bool = True, color: Any = None) -> Figure:
    """Distance to the exact values at tracked episodes, mean and 95% interval over seeds."""
    E = np.atleast_2d(np.asarray(errors, dtype=np.float64))
    x = np.asarray(episodes)
    m, lo, hi = mean_band(E, lower=0.0)  # a distance is never negative
    fig = ax.figure if ax is not None else new_figure(6, 3.5)
    ax = ax if ax is not None else fig.add_subplot()
    line, = ax.plot(x, m, label=label, color=color, lw=1.4)
    if log:  # a t-interval can dip below zero; never draw the band below the smallest seed's error
        lo = np.maximum(lo, E.min(axis=0))
    ax.fill_between(x, lo, hi, alpha=0.25, color=line.get_color(), lw=0)
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("episode")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=9)
    if label:
        ax.legend(fontsize=8)
    return fig


def plot_greedy_value(episodes: Sequence[int], values: np.ndarray, optimum: float | None = None, ax: Axes | None = None,
                      label: str | None = None, title: str | None = None, color: Any = None) -> Figure:
    """Exact start-state value of the greedy policy over training, with the optimum as a line.

    No policy beats the optimum, so the band stops at it when it is given.
    """
    fig = ax.figure if ax is not None else new_figure(6, 3.5)
    ax = ax if ax is not None else fig.add_subplot()
    Vv = np.atleast_2d(np.asarray(values, dtype=np.float64))
    m, lo, hi = mean_band(Vv, upper=optimum)
    line, = ax.plot(episodes, m, label=label, color=color, lw=1.4)
    ax.fill_between(episodes, lo, hi, alpha=0.25, color=line.get_color(), lw=0)
    if optimum is not None:
        ax.axhline(optimum, color="k", ls="--", lw=1, label="optimum V*(start)")
    ax.set_xlabel("episode")
    ax.set_ylabel("exact value of greedy policy")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    return fig


def plot_learning_summary(result, path: str | Path | None = None, title: str | None = None) -> Figure:
    """One figure for a :class:`~bellmanrl.tabular.LearnResult`: learning curve, tracked error and
    greedy value (when tracked), and the greedy policy on the grid (when the model has a layout)."""
    panels = ["curve"]
    if result.value_error is not None:
        panels.append("error")
        if result.greedy_value is not None:
            panels.append("greedy")
    mdp = result.mdp
    if mdp is not None and len(result.states) == mdp.n_states:
        panels.append("grid")
    fig = new_figure(4.2 * len(panels), 3.6)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    name = result.algo
    for ax, kind in zip(axes, panels):
        if kind == "curve":
            plot_learning_curve(result.returns, ax=ax, label=name, title="learning curve")
        elif kind == "error":
            plot_value_error(result.track_episodes, result.value_error, ax=ax, label=name,
                             title="distance to the exact values",
                             ylabel="||V - V*||_inf" if result.Q is not None else "||V - v_pi||_inf")
        elif kind == "greedy":
            plot_greedy_value(result.track_episodes, result.greedy_value, result.optimal_start_value, ax=ax,
                              label=name, title="greedy policy, exact value")
        else:
            from bellmanrl.viz.grid import plot_value_grid

            plot_value_grid(mdp, result.V, policy=result.policy, ax=ax, colorbar=False,
                            title="learned V and greedy policy" if result.policy is not None else "learned V")
    if title:
        fig.suptitle(title, fontsize=10)
    if path is not None:
        save_figure(fig, path)
    return fig
