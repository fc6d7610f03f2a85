"""Monte Carlo versus TD(0): prediction error against the exact v_pi, episode by episode.

Two problems, one policy each, many seeds (mean and 95% interval):

- Sutton & Barto's random walk (Example 6.2): states A..E, start in C, step left or right with
  probability 1/2, reward 1 on leaving E to the right; gamma 1, true values 1/6 .. 5/6, all
  estimates start at 0.5. TD(0) with alpha in {0.05, 0.1, 0.15}, constant-alpha MC with alpha
  in {0.01, 0.02, 0.04}, and first-visit MC with sample averages (alpha = 1/N);
- slippery FrozenLake 4x4 under the uniform random policy (gamma 0.9, start anywhere).

The error is the root-mean-square distance to the exact v_pi over non-terminal states,
measured after every episode; the figure goes to ``--out`` (default ``runs/examples``).

Run: ``.venv/bin/python examples/mc_vs_td_prediction.py [--quick] [--out DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bellmanrl.mdp import TabularMDP
from bellmanrl.tabular import TabularConfig, learn
from bellmanrl.viz.curves import plot_value_error
from bellmanrl.viz.figure import new_figure, save_figure


def random_walk() -> TabularMDP:
    """Terminal 0, A..E = 1..5, terminal 6; one action; reward 1 into state 6; start in C."""
    S = 7
    P = np.zeros((S, 1, S))
    R = np.zeros((S, 1, S))
    for s in range(1, 6):
        P[s, 0, s - 1] = 0.5
        P[s, 0, s + 1] = 0.5
    R[5, 0, 6] = 1.0
    P[0, 0, 0] = P[6, 0, 6] = 1.0
    initial = np.zeros(S)
    initial[3] = 1.0
    return TabularMDP(P, R, 1.0, terminal=[0, 6], initial=initial,
                      state_labels=["left end", "A", "B", "C", "D", "E", "right end"], name="random walk")


def frozen_lake(gamma: float = 0.9) -> TabularMDP:
    import gymnasium as gym

    base = gym.make("FrozenLake-v1", is_slippery=True).unwrapped
    return TabularMDP.from_gymnasium(base.P, 16, 4, gamma)  # uniform start over non-terminal states


def run(mdp, algo, episodes, seeds, alpha, schedule="constant", q_init=0.0):
    cfg = TabularConfig(episodes=episodes, alpha=alpha, alpha_schedule=schedule, q_init=q_init, max_steps=1000)
    return learn(algo, mdp, cfg, seeds=seeds, track_every=1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small budgets (tests)")
    ap.add_argument("--out", type=Path, default=Path("runs/examples"), help="folder for the figure")
    args = ap.parse_args(argv)
    seeds = 10 if args.quick else 100
    walk_eps, lake_eps = (30, 200) if args.quick else (100, 2000)

    walk = random_walk()
    fig = new_figure(11, 3.8)
    ax1, ax2 = fig.subplots(1, 2)
    print(f"random walk (S&B Example 6.2), {seeds} seeds, RMS error after {walk_eps} episodes:")
    final = {}
    for algo, alpha, sched in [("td0", 0.05, "constant"), ("td0", 0.1, "constant"), ("td0", 0.15, "constant"),
                               ("mc-every-visit", 0.01, "constant"), ("mc-every-visit", 0.02, "constant"),
                               ("mc-every-visit", 0.04, "constant"), ("mc-first-visit", 1.0, "1/n")]:
        res = run(walk, algo, walk_eps, seeds, alpha, sched, q_init=0.5)
        label = f"{algo} " + ("1/N" if sched == "1/n" else f"alpha={alpha}")
        plot_value_error(res.track_episodes, res.value_rmse, ax=ax1, label=label, log=False,
                         ylabel="RMS error vs exact v_pi", title="random walk")
        final[label] = res.value_rmse[:, -1]
        m = res.value_rmse[:, -1].mean()
        half = 1.96 * res.value_rmse[:, -1].std(ddof=1) / np.sqrt(seeds)
        print(f"  {label:<28} {m:.4f} +- {half:.4f}")
    print(f"  exact v_pi: {np.round(res.V_target[1:6], 4).tolist()} (1/6 .. 5/6)")

    lake = frozen_lake()
    print(f"FrozenLake 4x4, uniform random policy, gamma 0.9, {seeds} seeds, RMS error after {lake_eps} episodes:")
    for algo, alpha, sched in [("td0", 0.05, "constant"), ("mc-first-visit", 0.05, "constant"),
                               ("mc-first-visit", 1.0, "1/n"), ("mc-every-visit", 1.0, "1/n")]:
        res = run(lake, algo, lake_eps, seeds, alpha, sched)
        label = f"{algo} " + ("1/N" if sched == "1/n" else f"alpha={alpha}")
        plot_value_error(res.track_episodes, res.value_rmse, ax=ax2, label=label, log=True,
                         ylabel="RMS error vs exact v_pi", title="FrozenLake, random policy")
        m = res.value_rmse[:, -1].mean()
        half = 1.96 * res.value_rmse[:, -1].std(ddof=1) / np.sqrt(seeds)
        print(f"  {label:<28} {m:.4f} +- {half:.4f}")
    path = save_figure(fig, args.out / "mc_vs_td_prediction.png")
    print(f"figure: {path}")
    # The book's finding: on the random walk TD(0) beats constant-alpha MC at these step sizes.
    best_td = min(v.mean() for k, v in final.items() if k.startswith("td0"))
    best_mc = min(v.mean() for k, v in final.items() if k.startswith("mc-every"))
    print(f"best TD(0) {best_td:.4f} vs best constant-alpha MC {best_mc:.4f}: "
          f"{'TD(0) learns faster, as in the book' if best_td < best_mc else 'MC ahead at this budget'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
