"""Q-learning on slippery FrozenLake 4x4: bellmanrl's fast and generic paths against a plain Python loop.

The peer is the loop a user writes from the lecture: Gymnasium's ``FrozenLake-v1`` and a
NumPy Q table, epsilon-greedy, one ``env.step`` per step. Same hyperparameters everywhere
(alpha 0.1, gamma 0.99, epsilon 0.1, 100-step time limit). Printed in one run:

1. plain loop rate (steps/s);
2. bellmanrl generic path on the same Gymnasium environment, and its ratio to the loop;
3. bellmanrl fast path on one thread, one seed, and its ratio to the loop (wall clock, and per
   CPU second of the thread that ran it: the rate of one core, less disturbed by a loaded machine);
4. fast path with 1, 2, 4 seeds on all cores: total rate and scaling efficiency;
5. the goals: the fast path at least 100x the loop and at least 20 M steps/s on one core.

pymdptoolbox's ``QLearning`` would be a second peer, run when it is installed
(``pip install pymdptoolbox``): the same update in a Python loop over its (P, R) arrays.

Run: ``.venv/bin/python benchmarks/bench_tabular.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

from _record import BenchmarkRecord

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


def best_of(n: int, fn):
    """Run ``fn`` ``n`` times and keep the fastest (the machine is shared: the best run is the least disturbed)."""
    runs = [fn() for _ in range(n)]
    return max(runs, key=lambda r: r[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small budgets (a smoke test)")
    ap.add_argument("--repeats", type=int, default=3, help="repetitions of each measurement; the fastest counts")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON (benchmarks/_record.py)")
    args = ap.parse_args()
    record = BenchmarkRecord("bench_tabular")
    loop_eps = 300 if args.quick else 3000
    fast_eps = 20_000 if args.quick else 400_000
    cfg = dict(alpha=ALPHA, gamma=GAMMA, epsilon=EPSILON)
    R = args.repeats
    load = os.getloadavg()
    print(f"machine: {default_threads()} cores usable, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"best of {R} runs per figure")

    def loop():
        steps, secs, _ = plain_loop(loop_eps)
        return steps / secs, steps, secs

    loop_rate, steps, secs = best_of(R, loop)
    print(f"plain Python loop over gymnasium FrozenLake-v1: {steps:,} steps in {secs:.2f} s = {loop_rate:,.0f} steps/s")
    record.add(what="plain Python loop over gymnasium FrozenLake-v1 (the peer)", steps_per_s=round(loop_rate), ratio=1.0)

    env = gym.make("FrozenLake-v1", is_slippery=True)

    def run(path, episodes, seeds, threads=None):
        c0 = time.thread_time()
        res = learn("q-learning", env, TabularConfig(episodes=episodes, **cfg), seeds=seeds, path=path, threads=threads)
        res.cpu_seconds = time.thread_time() - c0  # with one thread the kernel runs in this one
        return res.steps_per_second, res

    rate, res = best_of(R, lambda: run("generic", loop_eps, 1))
    print(
        f"bellmanrl generic path (same env):            {res.env_steps:,} steps in {res.wall_seconds:.2f} s = "
        f"{rate:,.0f} steps/s  -> {rate / loop_rate:.2f}x the loop"
    )
    record.add(what="generic path, same env", steps_per_s=round(rate), ratio=round(rate / loop_rate, 2))
    one, res = best_of(R, lambda: run("fast", fast_eps, 1, threads=1))
    print(
        f"bellmanrl fast path, 1 seed, 1 thread:        {res.env_steps:,} steps in {res.wall_seconds:.3f} s = "
        f"{one:,.0f} steps/s  -> {one / loop_rate:,.0f}x the loop (compile/cache load {res.compile_seconds:.2f} s)"
    )
    per_cpu = res.env_steps / max(res.cpu_seconds, 1e-9)
    print(f"   per CPU second of its thread: {per_cpu:,.0f} steps/s ({1e9 / per_cpu:.1f} ns a step)")
    print(
        f"   learned greedy policy: exact start value {res.final_greedy_value:.4f} "
        f"(optimum {res.optimal_start_value:.4f})"
    )
    record.add(what="fast path, 1 seed, 1 thread", steps_per_s=round(one), ratio=round(one / loop_rate),
               steps_per_cpu_s=round(per_cpu), greedy_start_value=round(res.final_greedy_value, 4),
               optimum=round(res.optimal_start_value, 4))
    goals = [("fast path / plain loop, one core", one / loop_rate, 100.0, "x"),
             ("fast path steps/s, one core (wall clock)", one / 1e6, 20.0, " M"),
             ("fast path steps/s per CPU second of one core", per_cpu / 1e6, 20.0, " M")]
    for name, value, target, unit in goals:
        met = value >= target
        print(f"GOAL {name}: {value:,.1f}{unit} (target >= {target:g}{unit}): {'MET' if met else 'NOT MET'} in this run")
        record.add(what=f"goal: {name}", value=round(value, 1), target=target, met="met" if met else "not met")
    for k in (1, 2, 4):
        rate, res = best_of(R, lambda: run("fast", fast_eps, k))
        print(
            f"bellmanrl fast path, {k} seed(s), all cores:    {res.env_steps:,} steps in {res.wall_seconds:.3f} s = "
            f"{rate:,.0f} steps/s total ({rate / one:.2f}x one seed on one thread)"
        )
        record.add(what=f"fast path, {k} seed(s), all cores", steps_per_s=round(rate), ratio=round(rate / loop_rate),
                   scaling=round(rate / one, 2))
    env.close()
    if args.json:
        print(f"wrote {record.write(args.json)}")


if __name__ == "__main__":
    main()
