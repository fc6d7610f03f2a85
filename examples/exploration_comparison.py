"""Q-learning versus SARSA under several exploration strategies, with 95% confidence intervals.

Slippery FrozenLake 4x4, gamma 0.99, the same budget for every run. Strategies:

- epsilon-greedy, fixed epsilon 0.1;
- epsilon-greedy decaying exponentially per episode from 1.0 to a floor of 0.01;
- Boltzmann (softmax) with temperature decaying from 1.0 to 0.02;
- UCB count bonus (c = 0.5);
- optimistic initial values (Q = 1) with a greedy (epsilon 0) policy.

For each pair we report, over seeds: the mean (undiscounted) return of the last 10% of episodes,
the success rate within the 100-step limit (what the agent earned while still exploring) and the exact value of the final greedy policy (what it
learned), both as mean +- 95% t-interval; the optimum V*(start) is printed for reference.
Figures (learning curves, greedy value over training) go to ``--out``.

Run: ``.venv/bin/python examples/exploration_comparison.py [--quick] [--out DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bellmanrl.tabular import TabularConfig, learn
from bellmanrl.stats import mean_band
from bellmanrl.viz.curves import plot_greedy_value, plot_learning_curve
from bellmanrl.viz.figure import new_figure, save_figure


def strategies(episodes: int) -> dict[str, dict]:
    decay = 0.01 ** (1.0 / (0.6 * episodes))  # reach the floor 60% into the run
    return {
        "eps 0.1": dict(epsilon=0.1),
        "eps 1->0.01": dict(epsilon=1.0, epsilon_decay=decay, epsilon_min=0.01),
        "boltzmann": dict(exploration="boltzmann", temperature=1.0, temperature_decay=decay, temperature_min=0.02),
        "ucb c=0.5": dict(exploration="ucb", ucb_c=0.5),
        "optimistic": dict(epsilon=0.0, q_init=1.0),
    }


def load_model():
    try:
        from bellmanrl.envs import make_mdp

        return make_mdp("bellmanrl/FrozenLake-v0", map_name="4x4", is_slippery=True).with_gamma(0.99)
    except ImportError:  # pragma: no cover
        import gymnasium as gym

        from bellmanrl.mdp import TabularMDP

        base = gym.make("FrozenLake-v1", is_slippery=True).unwrapped
        return TabularMDP.from_gymnasium(base.P, 16, 4, 0.99, initial=base.initial_state_distrib)


def ci(x: np.ndarray) -> str:
    m, lo, hi = mean_band(np.asarray(x)[:, None])
    return f"{m[0]:.3f} +- {hi[0] - m[0]:.3f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small budgets (tests)")
    ap.add_argument("--out", type=Path, default=Path("runs/examples"), help="folder for the figures")
    args = ap.parse_args(argv)
    episodes, seeds = (1_000, 3) if args.quick else (20_000, 16)
    mdp = load_model()
    fig = new_figure(13, 7)
    axes = fig.subplots(2, 2)
    print(f"FrozenLake 4x4 slippery, gamma 0.99, {seeds} seeds x {episodes:,} episodes, alpha 0.05 (95% intervals)")
    print(f"{'algorithm':<12}{'strategy':<14}{'final return':>18}{'greedy exact value':>22}")
    optimum = None
    for row, algo in enumerate(("q-learning", "sarsa")):
        for name, params in strategies(episodes).items():
            cfg = TabularConfig(episodes=episodes, alpha=0.05, gamma=0.99, max_steps=100, **params)
            res = learn(algo, mdp, cfg, seeds=seeds, track_every=max(1, episodes // (10 if args.quick else 25)))
            optimum = res.optimal_start_value
            print(f"{algo:<12}{name:<14}{ci(res.final_returns):>18}{ci(res.greedy_value[:, -1]):>22}")
            plot_learning_curve(res.returns, ax=axes[row, 0], label=name, window=max(1, episodes // 50),
                                title=f"{algo}: return per episode")
            plot_greedy_value(res.track_episodes, res.greedy_value, None, ax=axes[row, 1], label=name,
                              title=f"{algo}: exact value of the greedy policy")
        axes[row, 1].axhline(optimum, color="k", ls="--", lw=1, label="V*(start)")
        axes[row, 1].legend(fontsize=7, loc="lower right")
    print(f"optimum V*(start) = {optimum:.4f}")
    path = save_figure(fig, args.out / "exploration_comparison.png")
    print(f"figure: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
