"""Benchmark: bellmanrl's FrozenLake against Gymnasium's FrozenLake-v1, in one run.

Three figures, each for both libraries and their ratio:

1. raw steps per second of the unwrapped environment (random actions, resets on episode end);
2. steps per second through ``make`` (the wrappers a user gets: time limit, order enforcing,
   passive checker);
3. time to build the exact model of a 64 x 64 random map (ours: ``make_mdp``, a validated
   sparse model; Gymnasium: constructing ``FrozenLakeEnv`` fills its ``P`` dict table -- and,
   separately, that plus ``TabularMDP.from_gymnasium`` to get arrays a planner can use).

Run: ``.venv/bin/python benchmarks/bench_envs.py [--steps N] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium
import numpy as np

from bellmanrl.envs import make, make_mdp
from bellmanrl.envs.frozen_lake import random_map
from bellmanrl.mdp import TabularMDP

from _record import parse_recorded


def steps_per_second(env, n: int, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 4, size=n)
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t0)


def best_of(fn, repeats: int = 3) -> float:
    return min(_timed(fn) for _ in range(repeats))


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200_000)
    args, record = parse_recorded(parser, "bench_envs")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {os.cpu_count()} CPUs, load average (1 min) {load:.1f}; gymnasium {gymnasium.__version__}")

    for label, ours, peer in [
        ("unwrapped env, 8x8 slippery", make("bellmanrl/FrozenLake-v0", map_name="8x8").unwrapped,
         gymnasium.make("FrozenLake-v1", map_name="8x8").unwrapped),
        ("through make(), 8x8 slippery", make("bellmanrl/FrozenLake-v0", map_name="8x8"),
         gymnasium.make("FrozenLake-v1", map_name="8x8")),
    ]:
        a = steps_per_second(ours, args.steps)
        b = steps_per_second(peer, args.steps)
        print(f"{label:<32} bellmanrl {a:>10,.0f} steps/s   gymnasium {b:>10,.0f} steps/s   ratio {a / b:5.2f}x")
        record.add(measure=f"steps/s, {label}", bellmanrl=round(a), gymnasium=round(b), ratio=round(a / b, 2))

    desc = list(random_map(64, 0.8, 0))
    t_ours = best_of(lambda: make_mdp("bellmanrl/FrozenLake-v0", desc=desc))

    def peer_model():
        g = gymnasium.make("FrozenLake-v1", desc=desc).unwrapped
        return TabularMDP.from_gymnasium(g.P, g.observation_space.n, 4, 1.0)

    t_table = best_of(lambda: gymnasium.make("FrozenLake-v1", desc=desc).unwrapped)
    t_peer = best_of(peer_model, repeats=1)
    print(f"{'model of a 64x64 random map':<32} bellmanrl {t_ours:>10.3f} s   (validated CSR model)")
    print(f"{'':<32} gymnasium {t_table:>10.3f} s   (P dict table only)   ratio {t_table / t_ours:5.2f}x")
    print(f"{'':<32} gymnasium {t_peer:>10.3f} s   (P table + TabularMDP.from_gymnasium, dense)   "
          f"ratio {t_peer / t_ours:5.1f}x")
    record.add(measure="seconds to the exact model of a 64x64 random map (P dict table only)",
               bellmanrl=round(t_ours, 4), gymnasium=round(t_table, 4), ratio=round(t_table / t_ours, 1))
    record.add(measure="seconds to the exact model of a 64x64 random map (P table + TabularMDP.from_gymnasium)",
               bellmanrl=round(t_ours, 4), gymnasium=round(t_peer, 4), ratio=round(t_peer / t_ours, 1))
    if args.json:
        print(f"wrote {record.write(args.json)}")


if __name__ == "__main__":
    main()
