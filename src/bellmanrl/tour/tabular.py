"""Tour section: the same FrozenLake solved by value iteration and learned by SARSA and Q-learning."""

from __future__ import annotations

import numpy as np

from bellmanrl.tour import TourContext, TourSection

ENV_ID = "bellmanrl/FrozenLake-v0"
GAMMA = 0.99


def _model():
    from bellmanrl.envs import make_mdp

    return make_mdp(ENV_ID, map_name="4x4", is_slippery=True).with_gamma(GAMMA)


def _solve(mdp):
    try:
        from bellmanrl.planning import value_iteration

        res = value_iteration(mdp, epsilon=1e-8)
        return res.V, res.policy
    except ImportError:  # pragma: no cover - planning family unavailable
        from bellmanrl.tabular.exact import greedy_policy, optimal_values

        V = optimal_values(mdp)
        return V, greedy_policy(mdp.q_from_v(V))


def section(ctx: TourContext) -> TourSection:
    """Value iteration's exact answer next to what SARSA and Q-learning learn from samples."""
    from bellmanrl.mdp.policy import format_policy
    from bellmanrl.tabular import TabularConfig, learn
    from bellmanrl.viz.curves import plot_greedy_value, plot_learning_curve
    from bellmanrl.viz.figure import new_figure, save_figure
    from bellmanrl.viz.grid import plot_value_grid

    mdp = _model()
    V_star, pi_star = _solve(mdp)
    start = float(mdp.initial @ V_star)
    episodes, seeds = (3_000, 2) if ctx.quick else (20_000, 4)
    cfg = TabularConfig(episodes=episodes, alpha=0.05, epsilon=0.1, gamma=GAMMA, max_steps=100, seed=ctx.seed)
    runs = {
        name: learn(name, mdp, cfg, seeds=seeds, path="fast", track_every=max(1, episodes // 30))
        for name in ("sarsa", "q-learning")
    }
    keep = ~mdp.terminal

    lines = [
        f"FrozenLake 4x4, slippery, gamma {GAMMA}: {seeds} seeds x {episodes:,} episodes per learner "
        "(compiled fast path, sampling the same model value iteration solves)",
        f"{'':<17}{'V(start)':>10}{'greedy exact':>14}{'max|V-V*|':>11}{'same actions':>14}{'steps/s':>13}",
        f"{'value iteration':<17}{start:>10.4f}{start:>14.4f}{0.0:>11.4f}{'16/16':>14}{'-':>13}",
    ]
    for name, res in runs.items():
        same = int(np.sum((res.policy == pi_star) | mdp.terminal))
        lines.append(
            f"{name:<17}{float(mdp.initial @ res.V):>10.4f}{res.final_greedy_value:>14.4f}"
            f"{float(np.max(np.abs(res.V - V_star)[keep])):>11.4f}{f'{same}/16':>14}{res.steps_per_second:>13,.0f}"
        )
    lines.append("policies (L D R U; '.' terminal):")
    def arrows(pi):
        return "".join("." if mdp.terminal[s] else c for s, c in enumerate(format_policy(pi, mdp.action_labels)))

    lines.append(f"  value iteration {arrows(pi_star)}")
    for name, res in runs.items():
        lines.append(f"  {name:<15} {arrows(res.policy)}")
    lines.append("SARSA learns the value of its epsilon-greedy behaviour (on-policy), so its V sits below V*;")
    lines.append("Q-learning learns toward V* itself, with the maximization bias of a noisy max.")

    figs = []
    fig = new_figure(13, 3.6)
    axes = fig.subplots(1, 3)
    plot_value_grid(mdp, V_star, policy=pi_star, ax=axes[0], colorbar=False, title="value iteration: V* and policy")
    for ax, (name, res) in zip(axes[1:], runs.items()):
        plot_value_grid(mdp, res.V, policy=res.policy, ax=ax, colorbar=False,
                        title=f"{name}: learned V, greedy policy")
    figs.append(save_figure(fig, ctx.run_dir / "tabular_frozenlake_grids.png"))

    fig = new_figure(11, 3.6)
    a1, a2 = fig.subplots(1, 2)
    for name, res in runs.items():
        plot_learning_curve(res.returns, ax=a1, label=name, title="return per episode (mean, 95% interval)")
        plot_greedy_value(res.track_episodes, res.greedy_value, None, ax=a2, label=name,
                          title="exact value of the greedy policy")
    a2.axhline(start, color="k", ls="--", lw=1, label="V*(start), value iteration")
    a2.legend(fontsize=8, loc="lower right")
    figs.append(save_figure(fig, ctx.run_dir / "tabular_frozenlake_learning.png"))
    return TourSection(title="Tabular learning: SARSA and Q-learning against value iteration", text="\n".join(lines),
                       figures=figs)
