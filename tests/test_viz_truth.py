"""Figures say what they show: labelled colour bars, start and goal cells, state names, one
unit per x axis, and bands that stay where the quantity can be."""

import numpy as np

from bellmanrl.envs import make_mdp
from bellmanrl.mdp import TabularMDP
from bellmanrl.viz import plot_value_grid, plot_value_sequence
from bellmanrl.viz.curves import plot_greedy_value, plot_learning_curve, plot_value_error
from bellmanrl.viz.grid import iteration_label


def _band(ax):
    (poly,) = ax.collections
    y = poly.get_paths()[0].vertices[:, 1]
    return y.min(), y.max()


def test_colorbars_are_labelled():
    m = make_mdp("bellmanrl/FrozenLake-v0")
    fig = plot_value_grid(m, np.linspace(0, 1, 16))
    assert fig.axes[1].get_ylabel() == "value V(s)"
    fig = plot_value_grid(m, np.zeros(16), label="success probability")
    assert fig.axes[1].get_ylabel() == "success probability"
    seq = plot_value_sequence(m, [np.zeros(16), np.ones(16)])
    assert seq.axes[-1].get_ylabel() == "value v_k(s)"


def test_start_and_goal_cells_are_marked():
    m = make_mdp("bellmanrl/FrozenLake-v0")  # S at state 0, G at state 15
    ax = plot_value_grid(m, np.zeros(16)).axes[0]
    marks = {t.get_text(): (round(t.get_position()[0]), round(t.get_position()[1] + 0.3)) for t in ax.texts
             if t.get_text() in ("start", "goal")}
    assert marks == {"start": (0, 0), "goal": (3, 3)}  # (column, row)


def test_a_model_without_layout_names_its_states():
    P = np.zeros((3, 1, 3))
    P[0, 0, 1] = P[1, 0, 2] = P[2, 0, 2] = 1.0
    m = TabularMDP(P, np.zeros((3, 1, 3)), 0.9, terminal=[2], state_labels=["cold", "warm", "hot"])
    ax = plot_value_grid(m, np.zeros(3)).axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["cold", "warm", "hot"]


def test_sweeps_and_policy_iterations_have_their_own_axes():
    from bellmanrl.planning import policy_iteration, value_iteration
    from bellmanrl.tour.planning import solver_figure

    mdp = make_mdp("bellmanrl/FrozenLake-v0").with_gamma(0.9)
    vi, pi = value_iteration(mdp), policy_iteration(mdp)
    fig = solver_figure(mdp, vi, pi)
    curves = [ax for ax in fig.axes if ax.lines and ax.get_yscale() == "log"]
    assert len(curves) == 2
    assert curves[0].get_xlabel() == "sweep k" and curves[1].get_xlabel().startswith("policy iteration k")
    assert len(curves[1].lines[0].get_xdata()) == len(pi.residuals) < len(vi.residuals)
    assert iteration_label("modified-policy-iteration").startswith("iteration k (partial")


def test_bands_stay_in_the_range_of_the_quantity():
    rng = np.random.default_rng(0)
    # success/failure episodes of two very different seeds: an unclipped t band (t_1 = 12.7) leaves [0, 1]
    R = np.stack([(rng.random(400) < 0.9), (rng.random(400) < 0.1)]).astype(float)
    lo, hi = _band(plot_learning_curve(R, window=20).axes[0])
    assert lo >= 0.0 and hi <= 1.0
    lo, _ = _band(plot_value_error([1, 2, 3], np.array([[1.0, 0.5, 0.01], [0.1, 0.9, 0.3]]), log=False).axes[0])
    assert lo >= 0.0  # a distance is never negative
    _, hi = _band(plot_greedy_value([1, 2, 3], np.array([[0.2, 0.7, 0.74], [0.6, 0.3, 0.7]]), optimum=0.74).axes[0])
    assert hi <= 0.74 + 1e-12  # no policy beats the optimum
