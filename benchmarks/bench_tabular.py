"""Q-learning on slippery FrozenLake 4x4: bellmanrl's fast and generic paths against a plain Python loop.

The peer is the loop a user writes from the lecture: Gymnasium's ``FrozenLake-v1`` and a
NumPy Q table, epsilon-greedy, one ``env.step`` per step. Same hyperparameters everywhere
(alpha 0.1, gamma 0.99, epsilon 0.1, 100-step time limit). Printed in one run:

1. plain loop rate (steps/s);
2. bellmanrl generic path on the same Gymnasium environment, and its ratio to the loop;
3. bellmanrl fast path on one thread, one seed, and its ratio to the loop;
4. fast path with 1, 2, 4 seeds on all cores: total rate and scaling efficiency.

Run: ``.venv/bin/python benchmarks/bench_tabular.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

from bellmanrl.tabular import TabularConfig, learn
from bellmanrl.tabular.kernels import default_threads

ALPHA, GAMMA, EPSILON = 0.1, 0.99, 0.1


def plain_loop(episodes: int, seed: int = 0) -> tuple[int, float, np.ndarray]:
    """The lecture's loop: returns (steps, seconds, Q)."""
    env = gym.make("FrozenLake-v1", is_slippery=True)
    rng = np.random.default_rng(seed)
    Q = np.zeros((16, 4))
    steps = 0
    t0 = time.perf_counter()
    s, _ = env.reset(seed=seed)
    for _ in range(episodes):
        s, _ = env.reset()
        done = False
        while not done:
            if rng.random() < EPSILON:
                a = int(rng.integers(4))
            else:
                a = int(np.argmax(Q[s]))
            s2, r, terminated, truncated, _ = env.step(a)
            target = r if terminated else r + GAMMA * np.max(Q[s2])
            Q[s, a] += ALPHA * (target - Q[s, a])
            s = s2
            done = terminated or truncated
            steps += 1
    return steps, time.perf_counter() - t0, Q


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small budgets (a smoke test)")
    args = ap.parse_args()
    loop_eps = 300 if args.quick else 3000
    fast_eps = 20_000 if args.quick else 400_000
    cfg = dict(alpha=ALPHA, gamma=GAMMA, epsilon=EPSILON)
    load = os.getloadavg()
    print(f"machine: {default_threads()} cores usable, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")

    steps, secs, _ = plain_loop(loop_eps)
    loop_rate = steps / secs
    print(f"plain Python loop over gymnasium FrozenLake-v1: {steps:,} steps in {secs:.2f} s = {loop_rate:,.0f} steps/s")

    env = gym.make("FrozenLake-v1", is_slippery=True)
    res = learn("q-learning", env, TabularConfig(episodes=loop_eps, **cfg), seeds=1, path="generic")
    print(
        f"bellmanrl generic path (same env):            {res.env_steps:,} steps in {res.wall_seconds:.2f} s = "
        f"{res.steps_per_second:,.0f} steps/s  -> {res.steps_per_second / loop_rate:.2f}x the loop"
    )

    res = learn("q-learning", env, TabularConfig(episodes=fast_eps, **cfg), seeds=1, path="fast", threads=1)
    one = res.steps_per_second
    print(
        f"bellmanrl fast path, 1 seed, 1 thread:        {res.env_steps:,} steps in {res.wall_seconds:.3f} s = "
        f"{one:,.0f} steps/s  -> {one / loop_rate:,.0f}x the loop (compile {res.compile_seconds:.2f} s)"
    )
    print(
        f"   learned greedy policy: exact start value {res.final_greedy_value:.4f} "
        f"(optimum {res.optimal_start_value:.4f})"
    )
    for k in (1, 2, 4):
        res = learn("q-learning", env, TabularConfig(episodes=fast_eps, **cfg), seeds=k, path="fast")
        rate = res.steps_per_second
        print(
            f"bellmanrl fast path, {k} seed(s), all cores:    {res.env_steps:,} steps in {res.wall_seconds:.3f} s = "
            f"{rate:,.0f} steps/s total ({rate / one:.2f}x one seed on one thread)"
        )
    env.close()


if __name__ == "__main__":
    main()
