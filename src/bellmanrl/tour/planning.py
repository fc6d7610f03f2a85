"""Tour section of :mod:`bellmanrl.planning`: dynamic programming on FrozenLake 4x4 (the lecture's example).

Solves slippery FrozenLake by value iteration and policy iteration (gamma = 0.99), shows that
they agree, prints values and arrows, replays the lecture's evaluation tables (gamma = 1,
synchronous, the optimal policy: v_1(14) = 1/3, v_2(14) = 4/9, v_2(13) = 1/9) and saves a
value heatmap with arrows, the residual curves and the v_k small multiples.
"""

from __future__ import annotations

import numpy as np

from bellmanrl.tour import TourContext, TourSection

#: The lecture's FrozenLake policy (optimal for the slippery 4x4 map), row by row.
LECTURE_POLICY = "LUUU L.L. UDL. .RD."


def section(ctx: TourContext) -> TourSection:
    """Value iteration vs policy iteration on FrozenLake 4x4, and the lecture's v_k tables."""
    from bellmanrl.envs import make_mdp
    from bellmanrl.mdp import parse_policy
    from bellmanrl.mdp.tables import policy_table, value_table
    from bellmanrl.planning import evaluate_policy, policy_iteration, value_iteration
    from bellmanrl.viz.figure import save_figure
    from bellmanrl.viz.grid import plot_value_sequence

    mdp = make_mdp("bellmanrl/FrozenLake-v0", map_name="4x4", is_slippery=True).with_gamma(0.99)
    vi = value_iteration(mdp, epsilon=1e-6)
    pi = policy_iteration(mdp, epsilon=1e-6)
    gap = float(np.max(np.abs(vi.V - pi.V)))
    same = bool(np.array_equal(vi.policy[~mdp.terminal], pi.policy[~mdp.terminal]))
    lines = [
        "Slippery FrozenLake 4x4, gamma = 0.99, epsilon = 1e-6:",
        f"  value iteration : {vi.iterations} sweeps, converged={vi.converged}, ||T V - V|| = {vi.residual:.2e}",
        f"  policy iteration: {pi.iterations} evaluations, converged={pi.converged}, ||T V - V|| = {pi.residual:.2e}",
        f"  max |V_VI - V_PI| = {gap:.1e} (bound epsilon/2 = 5e-7); same policy: {same}",
        "  V* (policy iteration):",
        value_table(mdp, pi.V),
        "  optimal policy:",
        policy_table(mdp, pi),
    ]

    lecture = mdp.with_gamma(1.0)
    policy = parse_policy(LECTURE_POLICY, lecture)
    ev = evaluate_policy(lecture, policy, theta=1e-10 if not ctx.quick else 1e-6, method="synchronous",
                         return_history=True)
    h = ev.history
    lines += [
        f"Lecture evaluation (gamma = 1, synchronous, policy {LECTURE_POLICY!r}):",
        f"  v_1(14) = {h[1][14]:.4f} (1/3), v_2(14) = {h[2][14]:.4f} (4/9), v_2(13) = {h[2][13]:.4f} (1/9);"
        f" v_pi(0) = {ev.V[0]:.4f} after {ev.iterations} sweeps",
    ]

    figures = [save_figure(solver_figure(mdp, vi, pi), ctx.run_dir / "planning_frozenlake_values.png")]
    seq = plot_value_sequence(lecture, h, ks=[0, 1, 2, 3, 5, 10, 20, len(h) - 1],
                              title="Policy evaluation v_k on FrozenLake (gamma = 1)")
    figures.append(save_figure(seq, ctx.run_dir / "planning_frozenlake_vk.png"))
    return TourSection(title="Planning: value and policy iteration on FrozenLake", text="\n".join(lines), figures=figures)


def solver_figure(mdp, vi, pi):
    """V* with the optimal policy, and each solver's residuals on its own axes.

    A value-iteration sweep and a policy-iteration step (a whole evaluation and an
    improvement) are different units, so the two residual curves never share an x axis.
    """
    from bellmanrl.viz.figure import new_figure
    from bellmanrl.viz.grid import iteration_label, plot_residuals, plot_value_grid

    fig = new_figure(14, 4)
    ax1, ax2, ax3 = fig.subplots(1, 3)
    plot_value_grid(mdp, pi.V, pi.policy, ax=ax1, title="FrozenLake 4x4: V* and optimal policy (gamma 0.99)")
    plot_residuals(vi.residuals, ax=ax2, threshold=vi.threshold, label="||V_k+1 - V_k||",
                   title="value iteration: residual per sweep", xlabel=iteration_label(vi.algo))
    plot_residuals(np.maximum(pi.residuals, 1e-17), ax=ax3, label="||T V_pi - V_pi||",
                   title="policy iteration: residual per iteration", xlabel=iteration_label(pi.algo))
    return fig
