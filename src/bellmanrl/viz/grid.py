"""Figures of grid models: value heatmaps with policy arrows, v_k small multiples, residuals.

Every function builds a :class:`matplotlib.figure.Figure` directly (the Agg canvas, never
``pyplot``), so nothing opens a window, no global figure state leaks between calls, and
figures can be made from worker threads. Pass ``ax=`` to draw into an existing axes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from bellmanrl.mdp.layout import layout_of
from bellmanrl.mdp.model import TabularMDP
from bellmanrl.viz.figure import new_figure, save_figure

__all__ = ["iteration_label", "plot_residuals", "plot_value_grid", "plot_value_sequence", "save_figure", "start_states"]

#: Arrow direction (dx, dy) in image coordinates (y grows downward) for grid action labels.
ARROW_DXY = {"left": (-1.0, 0.0), "down": (0.0, 1.0), "right": (1.0, 0.0), "up": (0.0, -1.0)}
TERMINAL_MARKS = {"H": "hole", "G": "goal", "+": "+", "-": "-", "T": "end"}


#: A model whose episodes start in at most this many states has them marked "start".
MAX_START_MARKS = 4


def start_states(mdp: TabularMDP) -> set[int]:
    """The states an episode can start in, when there are few enough to mark (else none)."""
    idx = np.flatnonzero(np.asarray(mdp.initial) > 0.0)
    return set(int(i) for i in idx) if idx.size <= MAX_START_MARKS else set()


def _direction(label: str) -> tuple[float, float] | None:
    low = str(label).lower()
    for name, dxy in ARROW_DXY.items():
        if low.startswith(name):
            return dxy
    return None


def _draw_grid(ax: Axes, mdp: TabularMDP, V: np.ndarray, policy: Any, title: str | None, fmt: str,
               vmin: float | None, vmax: float | None, cmap: str, show_values: bool) -> Any:
    lay = layout_of(mdp)
    V = np.asarray(V, dtype=np.float64)
    grid = lay.to_grid(V)
    finite = grid[np.isfinite(grid)]
    lo = float(finite.min()) if vmin is None and finite.size else vmin
    hi = float(finite.max()) if vmax is None and finite.size else vmax
    if lo is not None and hi is not None and lo == hi:
        lo, hi = lo - 1.0, hi + 1.0
    img = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=lo, vmax=hi, interpolation="nearest")
    ax.set_xticks(np.arange(lay.cols))
    ax.set_yticks(np.arange(lay.rows))
    ax.set_xticks(np.arange(lay.cols + 1) - 0.5, minor=True)
    ax.set_yticks(np.arange(lay.rows + 1) - 0.5, minor=True)
    ax.grid(which="minor", color="white", linewidth=1.5)
    ax.tick_params(which="both", length=0, labelsize=7)
    if mdp.layout is None:  # one row of states: name them, a column index says nothing
        ax.set_xticks(np.arange(lay.cols), [str(x) for x in mdp.state_labels], rotation=45 if lay.cols > 6 else 0,
                      ha="right" if lay.cols > 6 else "center")
        ax.set_yticks([])
    mid = (lo + hi) / 2 if lo is not None else 0.0
    starts = start_states(mdp)

    for r, line in enumerate(lay.cells):  # solid cells: grey with a hatch
        for c, ch in enumerate(line):
            if ch == "#":
                ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, facecolor="0.45", hatch="//", edgecolor="0.3"))

    pi = None if policy is None else np.asarray(policy)
    for s in range(mdp.n_states):
        r, c = (int(x) for x in lay.cell_of_state[s])
        txt_color = "white" if V[s] < mid else "black"
        if mdp.terminal[s]:
            ax.add_patch(Rectangle((c - 0.47, r - 0.47), 0.94, 0.94, fill=False, edgecolor="black", linewidth=2.0))
            mark = TERMINAL_MARKS.get(lay.cells[r][c], "end")
            ax.text(c, r - 0.3, mark, ha="center", va="center", fontsize=7, color=txt_color, fontweight="bold")
        elif s in starts:
            ax.add_patch(Rectangle((c - 0.47, r - 0.47), 0.94, 0.94, fill=False, edgecolor="black", linewidth=1.5,
                                   linestyle="--"))
            ax.text(c, r - 0.3, "start", ha="center", va="center", fontsize=7, color=txt_color, fontweight="bold")
        if show_values:
            ax.text(c, r + (0.3 if pi is not None and not mdp.terminal[s] else 0.0), fmt.format(V[s]),
                    ha="center", va="center", fontsize=8, color=txt_color)
        if pi is None or mdp.terminal[s]:
            continue
        probs = np.zeros(mdp.n_actions)
        if pi.ndim == 1:
            probs[int(pi[s])] = 1.0
        else:
            probs = pi[s]
        for a in np.flatnonzero(probs > 1e-12):
            dxy = _direction(mdp.action_labels[a])
            if dxy is None:  # not a grid move: write the action's name
                ax.text(c, r - 0.05, str(mdp.action_labels[a])[:6], ha="center", va="center", fontsize=7, color=txt_color)
                continue
            length = 0.32 * float(probs[a]) ** 0.5
            ax.arrow(c - dxy[0] * length / 2, r - 0.05 - dxy[1] * length / 2, dxy[0] * length, dxy[1] * length,
                     head_width=0.12, head_length=0.1, length_includes_head=True, color=txt_color, linewidth=1.2)
    if title:
        ax.set_title(title, fontsize=9)
    return img


def plot_value_grid(mdp: TabularMDP, V: Any, policy: Any = None, ax: Axes | None = None, title: str | None = None,
                    *, fmt: str = "{:.2f}", cmap: str = "viridis", vmin: float | None = None, vmax: float | None = None,
                    colorbar: bool = True, label: str = "value V(s)") -> Figure:
    """Heatmap of ``V`` on the model's grid, with policy arrows, start, terminal and solid cells marked.

    Parameters
    ----------
    mdp : TabularMDP
        Its ``layout`` places the states (a model without one is drawn as one row).
    V : array_like, shape (S,)
    policy : array_like, optional
        ``(S,)`` actions or ``(S, A)`` probabilities; arrows (length ~ sqrt(probability)) for
        actions labelled left/down/right/up, the action's name otherwise. None on terminals.
    ax : matplotlib Axes, optional
        Draw here instead of a new figure.
    title, fmt, cmap, vmin, vmax, colorbar
        Title, value format, colour map and range, whether to add a colour bar.
    label : str
        What the colours are, written on the colour bar.

    Notes
    -----
    A model without a layout is drawn as one row of cells named by its state labels. The
    start states (at most :data:`MAX_START_MARKS`) get a dashed outline and "start", terminal
    states a solid outline and their mark ("goal", "hole", "+", ...).

    Returns
    -------
    matplotlib.figure.Figure
    """
    V = np.asarray(V, dtype=np.float64)
    if V.shape != (mdp.n_states,):
        from bellmanrl.errors import ShapeError

        raise ShapeError(f"V has shape {V.shape}, the model has {mdp.n_states} states")
    lay = layout_of(mdp)
    if ax is None:
        fig = new_figure(min(1.0 + 1.0 * lay.cols, 12), min(0.6 + 1.0 * lay.rows, 12))
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    img = _draw_grid(ax, mdp, V, policy, title, fmt, vmin, vmax, cmap, show_values=lay.rows * lay.cols <= 400)
    if colorbar:
        fig.colorbar(img, ax=ax, shrink=0.8, label=label)
    return fig


def plot_value_sequence(mdp: TabularMDP, history: Sequence[Any], ks: Sequence[int] | None = None, *,
                        ncols: int = 4, fmt: str = "{:.2f}", cmap: str = "viridis", title: str | None = None) -> Figure:
    """Small multiples of ``v_k`` (the lecture's k = 0, 1, 2, ... tables) on one colour scale.

    Parameters
    ----------
    history : sequence of (S,) arrays
        ``history[k]`` is ``v_k``.
    ks : sequence of int, optional
        Which ``k`` to show; by default all when there are at most 8, else 0, 1, 2, 3 and
        four more spread to the last.
    """
    H = [np.asarray(v, dtype=np.float64) for v in history]
    if not H:
        from bellmanrl.errors import ShapeError

        raise ShapeError("history is empty: nothing to plot")
    n = len(H)
    if ks is None:
        ks = list(range(n)) if n <= 8 else sorted(set([0, 1, 2, 3] + np.linspace(4, n - 1, 4).round().astype(int).tolist()))
    ks = [int(k) for k in ks]
    for k in ks:
        if not -n <= k < n:
            from bellmanrl.errors import ShapeError

            raise ShapeError(f"k={k} is outside the history (0..{n - 1})")
    ks = [k % n for k in ks]
    lo = min(float(np.nanmin(H[k])) for k in ks)
    hi = max(float(np.nanmax(H[k])) for k in ks)
    lay = layout_of(mdp)
    ncols = max(1, min(int(ncols), len(ks)))
    nrows = -(-len(ks) // ncols)
    cell = 0.55 if lay.cols <= 8 else 0.3
    fig = new_figure(min(ncols * (0.4 + cell * lay.cols), 16), min(nrows * (0.6 + cell * lay.rows), 16))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    img = None
    for i, k in enumerate(ks):
        ax = axes[i // ncols][i % ncols]
        img = _draw_grid(ax, mdp, H[k], None, f"k = {k}", fmt, lo, hi, cmap, show_values=lay.rows * lay.cols <= 64)
        ax.set_xticks([])
        ax.set_yticks([])
    for j in range(len(ks), nrows * ncols):
        axes[j // ncols][j % ncols].set_axis_off()
    if img is not None:
        fig.colorbar(img, ax=axes.ravel().tolist(), shrink=0.8, label="value v_k(s)")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def plot_residuals(residuals: Sequence[float], ax: Axes | None = None, title: str | None = None, *,
                   threshold: float | None = None, label: str | None = None, xlabel: str = "iteration k") -> Figure:
    """The residual per iteration on a log scale (``max |v_{k+1} - v_k|`` or a Bellman residual).

    Zero residuals (an exact fixed point) are drawn at the smallest positive float so the
    log axis stays defined; ``threshold`` adds the stopping line. ``xlabel`` names the
    iteration (a value-iteration sweep and a policy-iteration step are different units:
    draw them on different axes, :func:`iteration_label`).
    """
    r = np.asarray(residuals, dtype=np.float64).ravel()
    if ax is None:
        fig = new_figure(5.0, 3.2)
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    if r.size:
        ax.semilogy(np.arange(1, r.size + 1), np.maximum(r, np.finfo(float).tiny), marker="." if r.size < 60 else None,
                    label=label)
    if threshold is not None and threshold > 0:
        ax.axhline(threshold, color="crimson", linestyle="--", linewidth=1, label=f"threshold {threshold:g}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("residual (log scale)")
    ax.grid(True, which="both", alpha=0.3)
    if label is not None or threshold is not None:
        ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def iteration_label(algo: str) -> str:
    """The x label of a solver's residual curve: what one of its iterations is.

    ``algo`` is a result's ``algo`` ("value iteration (jacobi)", "policy iteration", ...) or a
    command-line name ("value-iteration", ...).
    """
    name = str(algo).replace("-", " ").lower()
    if name.startswith("modified policy iteration"):
        return "iteration k (partial evaluation, then improvement)"
    if name.startswith("policy iteration"):
        return "policy iteration k (evaluation, then improvement)"
    if name.startswith("value iteration") or "evaluation" in name:
        return "sweep k"
    return "iteration k"
