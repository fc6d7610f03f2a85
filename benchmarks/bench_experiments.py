"""Wall time of a 32-trial Optuna study of tabular Q-learning on the maintenance problem.

Runs, one after another in one process, the same study (same objective, search space, seeds
and budget; pruning off so every trial does the same work):

1. ``bellmanrl tune`` machinery, local backend, 1 worker (in-process, SQLite storage);
2. the same with 2 local worker processes sharing the SQLite study;
3. the same as Ray tasks on a local Ray instance (2 CPUs), Ray start-up included and also
   reported separately;
4. the peer: what a user would write without bellmanrl -- a bare Optuna study in memory with
   ``study.optimize(objective, n_jobs=2)`` (threads) over the same objective function.

and prints wall times, the speed-up of 2 workers over 1 (target >= 1.7x on 2 cores), Ray's
overhead per task (a no-op task's round trip, and the extra wall time per trial of the Ray
study over the 2-process study) and the peer ratio. The load average is printed first and
last: on a shared machine the speed-up is only as good as the idle cores.

Usage::

    python benchmarks/bench_experiments.py [--trials 32] [--episodes 300] [--seeds 2] [--skip-ray]

Every trial trains Q-learning on the default maintenance environment (simulated Weibull
failures, so the learner's generic loop runs; episodes never terminate and are truncated at
200 steps), so a trial costs ``seeds * episodes * 200`` environment steps whatever its
parameters, and is scored by the exact value of its greedy policy on the environment's model.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from _record import parse_recorded

ENV = "bellmanrl/Maintenance-v0"
FALLBACK_ENV = "FrozenLake-v1"


def _load() -> str:
    return "load average %.2f %.2f %.2f" % os.getloadavg()


def _burn(n: int) -> float:
    """Pure-Python CPU work (no memory traffic, no locks): the ideal parallel workload."""
    x = 0
    for i in range(n):
        x += i * i
    return float(x)


def machine_speedup(n: int = 10_000_000) -> float:
    """Speed-up of 2 spawned processes over 1 on trivially parallel work, measured now.

    On an idle 2-core machine this is about 2.0; it is the ceiling for any 2-worker speed-up
    measured at the same moment, so the study's speed-up should be read against it.
    """
    import multiprocessing

    t0 = time.perf_counter()
    _burn(n)
    _burn(n)
    seq = time.perf_counter() - t0
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_burn, [10, 10])  # workers up
        t0 = time.perf_counter()
        pool.map(_burn, [n, n])
        par = time.perf_counter() - t0
    return seq / par


def _states(trials) -> str:
    """``"32 complete"`` or ``"3 complete, 29 FAIL -- INVALID (first error: ...)"``."""
    counts: dict[str, int] = {}
    for t in trials:
        counts[t["state"]] = counts.get(t["state"], 0) + 1
    text = ", ".join(f"{n} {k.lower()}" for k, n in sorted(counts.items()))
    errors = [t.get("error") for t in trials if t["state"] != "COMPLETE"]
    if errors:
        text += f" -- INVALID timing (first error: {errors[0]})"
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=32)
    ap.add_argument("--episodes", type=int, default=300)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1,
                    help="repeat every configuration, alternating the order; the minimum counts (for loaded machines)")
    ap.add_argument("--skip-ray", action="store_true")
    args, record = parse_recorded(ap, "bench_experiments")

    import optuna

    from bellmanrl.experiments.backends import Backend
    from bellmanrl.experiments.objectives import ObjectiveSpec, check_env, config_fields, env_model, run_trial
    from bellmanrl.experiments.spaces import default_space
    from bellmanrl.experiments.tune import tune

    env, env_kwargs, fixed = ENV, {}, {}
    try:
        check_env(ENV)
    except Exception:  # noqa: BLE001 - the maintenance family is missing: say so and fall back
        print(f"NOTE: {ENV} is not available; falling back to {FALLBACK_ENV}")
        env, env_kwargs, fixed = FALLBACK_ENV, {}, {}
    spec = ObjectiveSpec("q-learning", env, env_kwargs=env_kwargs, seeds=args.seeds, episodes=args.episodes, fixed=fixed)
    space = default_space("q-learning", config_fields("q-learning"))
    print(f"bench_experiments: {args.trials}-trial study of q-learning on {env} {env_kwargs}, "
          f"{args.seeds} seeds x {args.episodes} episodes per trial, pruning off, {args.rounds} round(s)")
    print(f"cores: {os.cpu_count()}, {_load()}")
    checks = [machine_speedup()]
    print(f"machine check: 2 processes over 1 on pure CPU work: {checks[0]:.2f}x (2.00x on an idle 2-core machine)")

    # Warm-up in this process: Numba's cache and the model, so run 1 is not charged for them.
    t0 = time.perf_counter()
    env_model(env, env_kwargs)
    run_trial(ObjectiveSpec("q-learning", env, env_kwargs=env_kwargs, seeds=1, episodes=10, fixed=fixed), {})
    print(f"warm-up (model build, compiled-kernel cache load): {time.perf_counter() - t0:.2f} s")

    root = Path(tempfile.mkdtemp(prefix="bench-exp-"))
    times: dict[str, list[float]] = {}
    ray_info: dict[str, float] = {}

    def run_tune(label: str, backend) -> None:
        t0 = time.perf_counter()
        out = tune(spec, space, args.trials, run_dir=root / f"{label}-{len(times.get(label, []))}".replace(" ", "_"),
                   backend=backend, prune=False)
        wall = time.perf_counter() - t0
        times.setdefault(label, []).append(wall)
        print(f"{label:<22} {wall:8.2f} s  ({wall / args.trials:.3f} s/trial, best {out.best_value:.4f}; "
              f"{_states(out.trials)}; of which writing CSV/figures {wall - out.wall_seconds:.1f} s)  [{_load()}]")

    def local1() -> None:
        run_tune("local, 1 worker", Backend("local", 1))

    def local2() -> None:
        run_tune("local, 2 workers", Backend("local", 2))

    def with_ray() -> None:
        import ray

        t0 = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
        ray_info["init"] = min(ray_info.get("init", 1e9), time.perf_counter() - t0)

        @ray.remote(num_cpus=1)
        def noop(i):
            return i

        ray.get([noop.remote(i) for i in range(20)])  # workers up
        n = 200
        t0 = time.perf_counter()
        for i in range(n):  # sequential round trips: the latency a trial pays
            ray.get(noop.remote(i))
        ray_info["task"] = min(ray_info.get("task", 1e9), (time.perf_counter() - t0) / n)
        try:
            run_tune("ray, 2 tasks", Backend("ray", 2))
        finally:
            ray.shutdown()

    def peer() -> None:
        # The peer: bare Optuna, in-memory storage, 2 threads, same objective function.
        optuna.logging.set_verbosity(optuna.logging.ERROR)

        def objective(trial):
            return run_trial(spec, space.suggest(trial)).value

        study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=len(times.get("peer", []))))
        t0 = time.perf_counter()
        study.optimize(objective, n_trials=args.trials, n_jobs=2, catch=(Exception,))
        wall = time.perf_counter() - t0
        times.setdefault("peer: optuna n_jobs=2", []).append(wall)
        states = _states([{"state": t.state.name, "error": t.system_attrs.get("fail_reason")} for t in study.trials])
        print(f"{'peer: optuna n_jobs=2':<22} {wall:8.2f} s  ({wall / args.trials:.3f} s/trial, best {study.best_value:.4f}; "
              f"{states})  [{_load()}]")

    order = [local1, local2] + ([] if args.skip_ray else [with_ray]) + [peer]
    try:
        for r in range(args.rounds):
            for step in (order if r % 2 == 0 else order[::-1]):
                step()
    finally:
        shutil.rmtree(root, ignore_errors=True)

    checks.append(machine_speedup())
    best = {k: min(v) for k, v in times.items()}
    one, two = best["local, 1 worker"], best["local, 2 workers"]
    print(f"machine check at the end: {checks[-1]:.2f}x")
    print()
    if args.rounds > 1:
        print("best of rounds: " + ", ".join(f"{k} {v:.2f} s" for k, v in best.items()))
    print(f"speed-up, 2 local workers over 1: {one / two:.2f}x (target >= 1.7x on 2 cores; "
          f"the machine itself gave {checks[0]:.2f}x / {checks[-1]:.2f}x for pure CPU work at start / end)")
    if "ray, 2 tasks" in best:
        ray_s = best["ray, 2 tasks"]
        print(f"speed-up, ray (2 tasks) over 1 local worker: {one / ray_s:.2f}x "
              f"({one / (ray_s + ray_info['init']):.2f}x counting ray.init)")
        print(f"ray overhead per task: {ray_info['task'] * 1e3:.2f} ms round trip of a no-op task; "
              f"{(ray_s - two) / args.trials * 1e3:+.0f} ms per trial vs 2 local processes; ray.init {ray_info['init']:.2f} s")
    peer_s = best["peer: optuna n_jobs=2"]
    print(f"ours (2 processes) vs peer (optuna threads, n_jobs=2): {two:.2f} s vs {peer_s:.2f} s, ratio {peer_s / two:.2f}x")
    print(f"end: {_load()}")
    for label, walls in times.items():
        record.add(configuration=label, trials=args.trials, seconds=round(min(walls), 2),
                   speed_up_over_1_worker=round(one / min(walls), 2))
    record.add(configuration="machine check: 2 processes over 1 on pure CPU work (start, end)",
               speed_up_over_1_worker=[round(checks[0], 2), round(checks[-1], 2)])
    if args.json:
        print(f"wrote {record.write(args.json)}")


if __name__ == "__main__":
    main()
