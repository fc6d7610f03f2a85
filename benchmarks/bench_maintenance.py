"""Environment steps per second of the maintenance environments, against a plain Python loop.

Run: ``.venv/bin/python benchmarks/bench_maintenance.py [--quick]``

Measured in one run, on the same machine:

1. ``Maintenance-v0`` stepped by a plain Python loop (``env.step`` with pre-drawn random
   actions), through ``gymnasium.make`` (with its wrappers) and on the unwrapped env.
   This plain loop is the peer: what a user writes without bellmanrl's learning paths.
2. Q-learning on the generic path of :func:`bellmanrl.tabular.learn` (a Python loop over the
   same Weibull environment, learning included).
3. Q-learning on the compiled fast path (``dynamics="model"``: the environment carries its
   exact model, so the learner samples from it in a Numba kernel, learning included).
4. ``MultiMaintenance-v0`` (PettingZoo parallel env, two machines) stepped by a plain loop,
   and independent Q-learners training in the simulator.

Figures are environment steps per wall-clock second (Python loops: best of 3 repetitions) (one step of the multi-machine env moves
both machines); ratios are against the plain loop over the unwrapped single-machine env.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium
import numpy as np

from _record import parse_recorded

from bellmanrl.envs.registry import make_parallel
from bellmanrl.maintenance.config import load_config
from bellmanrl.maintenance.iql import IQLConfig, train_iql
from bellmanrl.tabular import TabularConfig, learn


#: Each Python-loop figure is the best of this many repetitions (the machine is shared and noisy).
REPEATS = 3


def best_of(fn, *args) -> float:
    return max(fn(*args) for _ in range(REPEATS))


def plain_loop(env, steps: int, seed: int = 0) -> float:
    """Steps per second of ``env.step`` with pre-drawn uniform actions (reset at truncation)."""
    actions = np.random.default_rng(seed).integers(env.action_space.n, size=steps).tolist()
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def plain_parallel_loop(env, steps: int, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    n = env.action_space(env.possible_agents[0]).n
    draws = rng.integers(n, size=(steps, len(env.possible_agents))).tolist()
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for row in draws:
        if not env.agents:
            env.reset()
        env.step(dict(zip(env.possible_agents, row)))
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller budgets")
    args, record = parse_recorded(ap, "bench_maintenance")
    k = 0.2 if args.quick else 1.0
    steps = int(100_000 * k)
    cfg = load_config()
    print(f"bench_maintenance: load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    wrapped = gymnasium.make("bellmanrl/Maintenance-v0")
    plain_loop(wrapped.unwrapped, 5_000)  # warm-up (model build, caches)
    plain_wrapped = best_of(plain_loop, wrapped, steps)
    plain = best_of(plain_loop, wrapped.unwrapped, steps)
    print(f"plain loop, gymnasium.make(Maintenance-v0)  : {plain_wrapped:12,.0f} steps/s")
    print(f"plain loop, unwrapped Maintenance-v0        : {plain:12,.0f} steps/s   (the reference)")
    record.add(what="plain Python loop, unwrapped Maintenance-v0 (the peer)", steps_per_s=round(plain), ratio=1.0)
    record.add(what="plain Python loop, gymnasium.make(Maintenance-v0)", steps_per_s=round(plain_wrapped),
               ratio=round(plain_wrapped / plain, 2))

    tab = dict(alpha=0.1, epsilon=0.1, gamma=cfg.gamma, max_steps=cfg.horizon, seed=0)
    gen_eps = max(20, int(300 * k))
    res = learn("q-learning", lambda: gymnasium.make("bellmanrl/Maintenance-v0").unwrapped,
                TabularConfig(episodes=gen_eps, **tab), seeds=1, path="generic")
    gen = res.steps_per_second
    print(f"q-learning, generic path (Weibull env)      : {gen:12,.0f} steps/s   ({res.env_steps:,} steps; "
          f"x{gen / plain:.2f} the plain loop)")
    record.add(what="Q-learning, generic path (Weibull env)", steps_per_s=round(gen), ratio=round(gen / plain, 2))

    fast_eps = int(20_000 * k)
    env_model = gymnasium.make("bellmanrl/Maintenance-v0", dynamics="model")
    learn("q-learning", env_model, TabularConfig(episodes=10, **tab), seeds=1, path="fast")  # compile
    res = learn("q-learning", env_model, TabularConfig(episodes=fast_eps, **tab), seeds=1, path="fast", threads=1)
    fast1 = res.steps_per_second
    res2 = learn("q-learning", env_model, TabularConfig(episodes=fast_eps, **tab), seeds=2, path="fast")
    fast2 = res2.steps_per_second
    print(f"q-learning, fast path (exact model), 1 seed : {fast1:12,.0f} steps/s   ({res.env_steps:,} steps; "
          f"x{fast1 / plain:,.0f} the plain loop)")
    print(f"q-learning, fast path, 2 seeds in parallel  : {fast2:12,.0f} steps/s   ({res2.env_steps:,} steps; "
          f"x{fast2 / plain:,.0f} the plain loop)")
    record.add(what="Q-learning, fast path (exact model), 1 seed", steps_per_s=round(fast1), ratio=round(fast1 / plain))
    record.add(what="Q-learning, fast path, 2 seeds in parallel", steps_per_s=round(fast2), ratio=round(fast2 / plain))

    penv = make_parallel("bellmanrl/MultiMaintenance-v0")
    multi = best_of(plain_parallel_loop, penv, int(50_000 * k))
    print(f"plain loop, MultiMaintenance-v0 (2 machines): {multi:12,.0f} steps/s   (x{multi / plain:.2f} the single-machine loop)")
    record.add(what="plain Python loop, MultiMaintenance-v0 (2 machines)", steps_per_s=round(multi), ratio=round(multi / plain, 2))
    iql_eps = max(10, int(100 * k))
    mcfg = load_config("multi")
    t0 = time.perf_counter()
    train_iql(mcfg, IQLConfig(episodes=iql_eps), seed=0)
    iql = iql_eps * mcfg.horizon / (time.perf_counter() - t0)
    print(f"independent Q-learners (2 machines)         : {iql:12,.0f} steps/s   (x{iql / multi:.2f} the multi plain loop)")
    record.add(what="independent Q-learners, 2 machines", steps_per_s=round(iql), ratio=round(iql / plain, 2))
    if args.json:
        print(f"wrote {record.write(args.json)}")


if __name__ == "__main__":
    main()
