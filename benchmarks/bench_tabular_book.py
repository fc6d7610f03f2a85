"""Sutton & Barto's chapter 2, 5 and 8 experiments: bellmanrl's compiled paths against what a user would write.

Printed in one run:

1. the bandit testbed (epsilon-greedy 0.1, 10 arms, sample averages): ``bellmanrl.tabular.bandits``
   against the NumPy loop a user writes with the runs as a batch axis (one Python step per pull,
   vectorized over runs); runs x steps per second;
2. Monte Carlo with exploring starts on Blackjack: the compiled path on the exact model against
   the generic path on Gymnasium's ``Blackjack-v1`` (through ``BlackjackExploringStarts``);
   episodes per second;
3. Dyna-Q and prioritized sweeping with 50 planning steps on the Dyna maze: compiled against
   generic; real steps per second (each followed by up to 50 planning updates).

Run: ``.venv/bin/python benchmarks/bench_tabular_book.py [--quick]``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np

from bellmanrl.envs.blackjack import BlackjackExploringStarts, blackjack_mdp
from bellmanrl.tabular import TabularConfig, learn
from bellmanrl.tabular.bandits import run_bandit


def numpy_bandit(runs: int, steps: int, epsilon: float = 0.1, k: int = 10, seed: int = 0) -> np.ndarray:
    """The user's vectorized testbed: all runs at once, one NumPy step per pull; % optimal per step."""
    rng = np.random.default_rng(seed)
    q_star = rng.normal(size=(runs, k))
    best = q_star.argmax(axis=1)
    Q = np.zeros((runs, k))
    N = np.zeros((runs, k))
    rows = np.arange(runs)
    optimal = np.zeros(steps)
    for t in range(steps):
        greedy = np.argmax(Q + 1e-9 * rng.random((runs, k)), axis=1)  # random tie-breaking
        explore = rng.random(runs) < epsilon
        a = np.where(explore, rng.integers(k, size=runs), greedy)
        r = q_star[rows, a] + rng.normal(size=runs)
        N[rows, a] += 1
        Q[rows, a] += (r - Q[rows, a]) / N[rows, a]
        optimal[t] = np.mean(a == best)
    return optimal


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small budgets")
    args = ap.parse_args(argv)
    runs, steps = (500, 500) if args.quick else (2000, 1000)

    run_bandit("epsilon-greedy", runs=2, steps=2)  # compile (or load the cache) outside the timing
    t0 = time.perf_counter()
    ours = run_bandit("epsilon-greedy", runs=runs, steps=steps)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    peer = numpy_bandit(runs, steps)
    t_peer = time.perf_counter() - t0
    print(f"bandit testbed, {runs} runs x {steps} steps, epsilon-greedy 0.1:")
    print(f"  bellmanrl compiled  {runs * steps / t_ours:12,.0f} pulls/s  ({t_ours:.3f} s; % optimal at the end "
          f"{100 * ours.optimal_fraction[-50:].mean():.1f})")
    print(f"  NumPy over runs     {runs * steps / t_peer:12,.0f} pulls/s  ({t_peer:.3f} s; % optimal at the end "
          f"{100 * peer[-50:].mean():.1f})  -> {t_peer / t_ours:.1f}x")

    episodes_fast, episodes_gen = (200_000, 5_000) if args.quick else (1_000_000, 20_000)
    cfg = TabularConfig(episodes=episodes_fast, alpha_schedule="1/n")
    fast = learn("mc-exploring-starts", blackjack_mdp(), cfg, exact=False)
    t0 = time.perf_counter()
    learn("mc-exploring-starts", BlackjackExploringStarts(gymnasium.make("Blackjack-v1")),
          cfg.replace(episodes=episodes_gen))
    t_gen = time.perf_counter() - t0
    print("Monte Carlo ES on Blackjack:")
    print(f"  compiled, exact model       {episodes_fast / fast.wall_seconds:12,.0f} episodes/s")
    print(f"  generic, Gymnasium + wrapper {episodes_gen / t_gen:11,.0f} episodes/s  -> "
          f"{(episodes_fast / fast.wall_seconds) / (episodes_gen / t_gen):.0f}x")

    seeds = 5 if args.quick else 20
    dcfg = TabularConfig(episodes=30, planning_steps=50)
    for algo in ("dyna-q", "prioritized-sweeping"):
        res = {path: learn(algo, "bellmanrl/DynaMaze-v0", dcfg, seeds=seeds, path=path, exact=False)
               for path in ("fast", "generic")}
        print(f"{algo} (50 planning steps), Dyna maze, {seeds} seeds x 30 episodes:")
        for path, r in res.items():
            print(f"  {path:<8} {r.env_steps / r.wall_seconds:12,.0f} real steps/s")
        rate = {p: r.env_steps / r.wall_seconds for p, r in res.items()}
        print(f"  -> {rate['fast'] / rate['generic']:.0f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
