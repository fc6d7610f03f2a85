"""bellmanrl PPO against Stable-Baselines3 PPO on CartPole-v1, side by side in one run.

Both use rl-baselines3-zoo's CartPole-v1 hyperparameters (``[zoo."CartPole-v1"]`` of
``bellmanrl/deep/presets/ppo.toml``): 8 envs, n_steps 32, batch 256, gae_lambda 0.8,
gamma 0.98, 20 epochs, ent_coef 0, learning rate linear from 1e-3, clip range linear from 0.2,
the same [64, 64] tanh actor and critic, 100k environment steps. Torch threads are set to the
same count for both (``--threads``, default 1). For each seed the two libraries run one after
the other (so a change in machine load hits both), timed from ``learn``/``train`` start to end
(imports and model construction outside the clock for SB3; env creation is inside ours, as it
is part of ``train``), then each policy is evaluated deterministically over 20 episodes with the
same episode seeds (10_000 onward).

Usage::

    python benchmarks/bench_deep_ppo.py               # seeds 0,1,2, 100k steps
    python benchmarks/bench_deep_ppo.py --seeds 0 --quick

``run(seeds, quick)`` returns the rows; ``benchmarks/bench_deep.py`` calls it.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

from _record import BenchmarkRecord

ENV_ID = "CartPole-v1"
STEPS = 100_000
QUICK_STEPS = 4_096
EVAL_EPISODES = 20
EVAL_SEED = 10_000


def _evaluate(act, episodes: int) -> tuple[float, float]:
    from bellmanrl.deep.evaluation import run_episodes

    rets, _ = run_episodes(act, ENV_ID, episodes, EVAL_SEED, deterministic=True)
    return float(np.mean(rets)), float(np.std(rets))


def run_ours(seed: int, steps: int, episodes: int) -> tuple[float, float, float]:
    """Train bellmanrl PPO with the zoo preset; ``(seconds, eval mean, eval std)``."""
    from bellmanrl.deep import ppo
    from bellmanrl.deep.registry import resolve_config

    _, cfg = resolve_config("ppo", ENV_ID, preset="zoo", overrides={"seed": seed, "total_timesteps": steps})
    t0 = time.perf_counter()
    res = ppo.train(cfg)
    seconds = time.perf_counter() - t0
    return (seconds, *_evaluate(ppo.make_policy(res.state, cfg), episodes))


def sb3_ppo(seed: int, env_id: str = ENV_ID):
    """Stable-Baselines3's PPO with rl-baselines3-zoo's hyperparameters (our ``zoo`` preset), zoo's linear schedules."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from bellmanrl.deep.registry import preset_values

    z = preset_values("ppo", env_id, "zoo")
    lr0, clip0 = z["learning_rate"], z["clip_range"]
    env = make_vec_env(env_id, n_envs=z["n_envs"], seed=seed)
    return PPO("MlpPolicy", env, n_steps=z["n_steps"], batch_size=z["batch_size"], gae_lambda=z["gae_lambda"],
               gamma=z["gamma"], n_epochs=z["n_epochs"], ent_coef=z["ent_coef"],
               learning_rate=lambda p: p * lr0, clip_range=lambda p: p * clip0,  # zoo's lin_ schedules
               seed=seed, verbose=0, device="cpu")


def run_sb3(seed: int, steps: int, episodes: int, flush_denormals: bool = False) -> tuple[float, float, float]:
    """Train Stable-Baselines3 PPO with the same zoo hyperparameters; ``(seconds, eval mean, eval std)``.

    ``flush_denormals`` sets the thread's float mode for SB3's run: off (SB3's default, as a user
    gets it) unless asked; bellmanrl's own training turns flush-to-zero on, and the setting
    would otherwise carry over to SB3 in this process.
    """
    import torch

    torch.set_flush_denormal(flush_denormals)
    model = sb3_ppo(seed)
    t0 = time.perf_counter()
    model.learn(steps)
    seconds = time.perf_counter() - t0

    def act(obs, deterministic=True):
        with torch.no_grad():
            return model.predict(obs, deterministic=deterministic)[0]

    return (seconds, *_evaluate(act, episodes))


def run(seeds=(0, 1, 2), quick: bool = False, threads: int = 1, echo=None, sb3_flush_denormals: bool = False) -> list[dict]:
    """One row per seed: ``case, seed, steps, ours_s, ours_eval, ours_eval_std, sb3_s, sb3_eval, sb3_eval_std``."""
    import torch

    torch.set_num_threads(int(threads))
    # torch imports torch._dynamo when the first optimizer of a process is built (seconds); pay it
    # here, outside both clocks, so that neither library is charged for it
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])
    from bellmanrl.deep.envs import make_env

    make_env(ENV_ID).close()  # and bellmanrl's environment registry (imports scipy) once
    steps = QUICK_STEPS if quick else STEPS
    episodes = 3 if quick else EVAL_EPISODES
    rows = []
    for seed in seeds:
        ours = run_ours(int(seed), steps, episodes)
        sb3 = run_sb3(int(seed), steps, episodes, sb3_flush_denormals)
        row = {"case": "ppo-cartpole", "seed": int(seed), "steps": steps, "threads": torch.get_num_threads(),
               "ours_s": ours[0], "ours_eval": ours[1], "ours_eval_std": ours[2],
               "sb3_s": sb3[0], "sb3_eval": sb3[1], "sb3_eval_std": sb3[2], "sb3_flush_denormals": sb3_flush_denormals,
               "ratio": round(sb3[0] / ours[0], 2)}
        rows.append(row)
        if echo is not None:
            echo(row)
    return rows


def _print_row(row: dict) -> None:
    print(f"ppo-cartpole seed {row['seed']}  bellmanrl {row['ours_s']:6.1f} s  eval {row['ours_eval']:6.1f}"
          f" +- {row['ours_eval_std']:5.1f}   |   SB3 {row['sb3_s']:6.1f} s  eval {row['sb3_eval']:6.1f}"
          f" +- {row['sb3_eval_std']:5.1f}   |   ratio {row['sb3_s'] / row['ours_s']:.2f}x", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="bellmanrl PPO vs Stable-Baselines3 PPO, CartPole-v1, 100k steps")
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated seeds")
    ap.add_argument("--quick", action="store_true", help="tiny budget: checks that it runs")
    ap.add_argument("--threads", type=int, default=1, help="torch threads for both libraries")
    ap.add_argument("--sb3-flush-denormals", action="store_true",
                    help="run SB3 with flush-to-zero on too (bellmanrl turns it on; SB3's default is off)")
    ap.add_argument("--json", metavar="PATH", help="also write the rows, with date and machine, as JSON (benchmarks/_record.py)")
    args = ap.parse_args(argv)
    record = BenchmarkRecord("bench_deep_ppo")
    if importlib.util.find_spec("stable_baselines3") is None:
        print("bench_deep_ppo: stable-baselines3 is not installed (pip install -e '.[bench]')", file=sys.stderr)
        return 1
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    print(f"PPO CartPole-v1, {QUICK_STEPS if args.quick else STEPS} steps, zoo hyperparameters, "
          f"torch threads {args.threads}", flush=True)
    rows = run(seeds, args.quick, args.threads, echo=_print_row, sb3_flush_denormals=args.sb3_flush_denormals)
    ours = np.mean([r["ours_s"] for r in rows])
    sb3 = np.mean([r["sb3_s"] for r in rows])
    print(f"\nmeans over {len(rows)} seed(s): bellmanrl {ours:.1f} s (eval {np.mean([r['ours_eval'] for r in rows]):.1f})"
          f"  SB3 {sb3:.1f} s (eval {np.mean([r['sb3_eval'] for r in rows]):.1f})  ratio {sb3 / ours:.2f}x")
    if args.json:
        record.rows = rows
        print(f"wrote {record.write(args.json)}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    sys.exit(main())
