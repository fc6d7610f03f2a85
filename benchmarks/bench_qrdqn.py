"""bellmanrl's QR-DQN against sb3-contrib's QRDQN, side by side in one run.

CartPole-v1 with rl-baselines3-zoo's QR-DQN hyperparameters (hyperparams/qrdqn.yml: 50k steps,
10 quantiles, 256-256 net, 128 gradient steps every 256 steps, target copied every 10 steps) for
both libraries: our ``--preset zoo`` table, passed field by field to sb3-contrib
(:func:`bench_deep.sb3_q_kwargs`). For each seed: the wall-clock training time of each library
(imports and env creation outside the clock), the ratio sb3-contrib / bellmanrl, and the mean
return of 20 deterministic evaluation episodes (episode seeds 10_000.., the same for both). The
two libraries alternate seed by seed, so that a change in machine load hits both; torch runs on
``--threads`` threads (default 1) for both. The summary gives each library's mean over seeds
with its Student-t 95% interval (:func:`bellmanrl.stats.t_interval`).

Usage::

    python benchmarks/bench_qrdqn.py                                   # seeds 0-4
    python benchmarks/bench_qrdqn.py --seeds 0 --quick                 # tiny budget: checks that it runs
    python benchmarks/bench_qrdqn.py --json docs/benchmarks/data/qrdqn.json

Rows are printed as they finish; ``--json PATH`` also writes them, with date and machine
(``_record.py``), followed by one summary row per library column.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from _record import BenchmarkRecord
from bench_deep import add_peer_options, learn_and_evaluate_sb3, run_ours, sb3_q_kwargs

ENV_ID = "CartPole-v1"


def run_sb3(env_id: str, steps: int, seed: int, episodes: int, flush_denormals: bool = False) -> tuple[float, float]:
    import gymnasium as gym
    import torch
    from sb3_contrib import QRDQN

    from bellmanrl.deep.registry import preset_values

    torch.set_flush_denormal(flush_denormals)  # sb3-contrib's default (off) unless asked; ours turns it on itself
    z = preset_values("qrdqn", env_id, "zoo")
    model = QRDQN("MlpPolicy", gym.make(env_id), **sb3_q_kwargs(z),
                  policy_kwargs={"net_arch": list(z["hidden"]), "n_quantiles": z["n_quantiles"]},
                  seed=seed, verbose=0, device="cpu")
    return learn_and_evaluate_sb3(model, env_id, steps, episodes)


def warm_up() -> None:
    """Pay one-off costs (lazy imports, first-call kernel setup) of both libraries outside the clocks."""
    import gymnasium as gym
    from sb3_contrib import QRDQN

    from bellmanrl.deep import qrdqn

    qrdqn.train(qrdqn.Config(env_id=ENV_ID, total_timesteps=400, learning_starts=100, hidden=(256, 256), n_quantiles=10))
    QRDQN("MlpPolicy", gym.make(ENV_ID), learning_starts=100, verbose=0, device="cpu",
          policy_kwargs={"net_arch": [256, 256], "n_quantiles": 10}).learn(400)


def summary_rows(rows: list[dict]) -> list[dict]:
    """Mean and Student-t 95% interval over seeds of each column, ours and sb3-contrib's."""
    from bellmanrl.stats import t_interval

    out = {"case": rows[0]["case"], "seed": f"mean of {len(rows)} (95% t interval)"}
    for key in ("ours_s", "sb3_s", "ours_eval", "sb3_eval"):
        iv = t_interval([r[key] for r in rows])
        out[key] = f"{iv.mean:.1f} [{iv.low:.1f}, {iv.high:.1f}]" if len(rows) > 1 else f"{iv.mean:.1f}"
    out["ratio"] = round(float(np.mean([r["sb3_s"] for r in rows]) / np.mean([r["ours_s"] for r in rows])), 2)
    return [out]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_peer_options(ap, seeds="0,1,2,3,4", peer="sb3-contrib")
    args = ap.parse_args(argv)
    record = BenchmarkRecord("bench_qrdqn")
    import sb3_contrib
    import torch

    torch.set_num_threads(args.threads)
    seeds = [int(s) for s in args.seeds.split(",")]
    steps = 2_000 if args.quick else 50_000
    episodes = 3 if args.quick else args.episodes
    print(f"bench_qrdqn: torch {torch.__version__}, sb3-contrib {sb3_contrib.__version__}, {torch.get_num_threads()} "
          f"thread(s), {os.cpu_count()} CPUs, load average at start {os.getloadavg()[0]:.2f}", flush=True)
    warm_up()
    rows: list[dict] = []
    for seed in seeds:
        ours_s, ours_eval = run_ours("qrdqn", ENV_ID, steps, seed, episodes)
        sb3_s, sb3_eval = run_sb3(ENV_ID, steps, seed, episodes, args.sb3_flush_denormals)
        row = {"case": "qrdqn-cartpole", "env_id": ENV_ID, "steps": steps, "seed": seed, "ours_s": round(ours_s, 2),
               "sb3_s": round(sb3_s, 2), "ours_eval": round(ours_eval, 1), "sb3_eval": round(sb3_eval, 1),
               "ratio": round(sb3_s / ours_s, 2), "threads": args.threads, "load": round(os.getloadavg()[0], 2)}
        print(f"seed {seed}  bellmanrl {ours_s:7.1f} s  eval {ours_eval:6.1f}   |   sb3-contrib {sb3_s:7.1f} s  "
              f"eval {sb3_eval:6.1f}   |   ratio {sb3_s / ours_s:.2f}x   (load {row['load']:.2f})", flush=True)
        rows.append(row)
    summary = summary_rows(rows)
    s = summary[0]
    print(f"\nsummary over {len(rows)} seed(s), mean [95% t interval]:\n  bellmanrl    {s['ours_s']} s, eval {s['ours_eval']}"
          f"\n  sb3-contrib  {s['sb3_s']} s, eval {s['sb3_eval']}\n  ratio of the mean times {s['ratio']}x")
    print(f"load average at end {os.getloadavg()[0]:.2f}")
    if args.json:
        record.rows = rows + summary
        print(f"wrote {record.write(args.json)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
