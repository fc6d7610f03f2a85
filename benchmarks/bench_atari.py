"""DQN on Atari pixels, bellmanrl against Stable-Baselines3 in one run: agent steps per second.

Both libraries train DQN with rl-baselines3-zoo's Atari hyperparameters (our ``--preset zoo``:
buffer 100k, Adam 1e-4, batch 32, train every 4 steps, target every 1000, epsilon to 0.01 over
10% of training) on the same game, with the same preprocessing (no-op starts, frame skip 4
with max-pooling, 84x84 grayscale, 4 frames stacked, clipped rewards and lost lives for
learning; SB3's ``AtariWrapper`` + ``VecFrameStack``, ours ``bellmanrl.envs.atari``), the same
ALE v5 game (sticky actions 0.25, asked for with ``frameskip=1`` so that the wrappers skip), one
environment, CPU, 1 torch thread each. The clock covers ``train`` / ``learn`` only.

One change to the zoo on both sides: ``learning_starts`` is 10k instead of 100k, since 50k
steps with 100k random steps first would measure no learning at all; with 10k, 40k of the 50k
steps train (10k gradient steps of the Nature CNN on 32 stacks).

Usage::

    python benchmarks/bench_atari.py                        # Breakout and Pong, 50k steps each
    python benchmarks/bench_atari.py --steps 20000          # shorter, for a loaded machine
    python benchmarks/bench_atari.py --quick                # 2k steps (learning from 1k): checks that it runs

The goal is at least 2x SB3's steps per second. Each run reports agent steps per second of
wall-clock time and per second of the process's CPU time: on a shared machine the wall clock
measures the neighbours' load as much as the code, so the goal is judged on CPU time (one torch
thread each, so CPU time is the work done). Each line prints both ratios and whether the goal
was met. ``--json PATH`` writes the rows with date, machine and load (``_record.py``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from _record import BenchmarkRecord

GAMES = ("ALE/Breakout-v5", "ALE/Pong-v5")
GOAL = 2.0


def zoo(steps: int, learning_starts: int) -> dict:
    from bellmanrl.deep.registry import preset_values

    z = preset_values("dqn", GAMES[0], "zoo")
    z.update(total_timesteps=steps, learning_starts=learning_starts)
    return z


def run_ours(env_id: str, z: dict, seed: int) -> tuple[float, float, int]:
    from bellmanrl.deep import dqn
    from bellmanrl.deep.registry import resolve_config

    _, cfg = resolve_config("dqn", env_id, preset="zoo", overrides={**z, "seed": seed, "torch_threads": 1})
    t0, c0 = time.perf_counter(), time.process_time()
    res = dqn.train(cfg)
    return time.perf_counter() - t0, time.process_time() - c0, len(res.episode_returns)


def run_sb3(env_id: str, z: dict, seed: int) -> tuple[float, float, int]:
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.env_util import make_atari_env
    from stable_baselines3.common.vec_env import VecFrameStack

    from bellmanrl.envs.atari import register_ale

    register_ale()  # gym.register_envs(ale_py), which SB3 leaves to its user
    torch.set_num_threads(1)
    env = VecFrameStack(make_atari_env(env_id, n_envs=1, seed=seed, env_kwargs={"frameskip": 1}), n_stack=4)
    model = DQN("CnnPolicy", env, learning_rate=z["learning_rate"], buffer_size=z["buffer_size"],
                learning_starts=z["learning_starts"], batch_size=z["batch_size"], gamma=z["gamma"],
                target_update_interval=z["target_update_interval"], train_freq=z["train_freq"],
                gradient_steps=z["gradient_steps"], exploration_fraction=z["exploration_fraction"],
                exploration_final_eps=z["exploration_final_eps"], max_grad_norm=z["max_grad_norm"],
                seed=seed, verbose=0, device="cpu")
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(z["total_timesteps"])
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    episodes = len(model.ep_info_buffer)  # Monitor's games (up to its window of 100)
    env.close()
    return seconds, cpu, episodes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--games", default=",".join(GAMES), help="comma-separated ALE ids")
    ap.add_argument("--steps", type=int, default=50_000, help="agent steps per run")
    ap.add_argument("--learning-starts", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="2k steps, learning from 1k (a smoke run, figures meaningless)")
    ap.add_argument("--json", metavar="PATH", help="also write the rows, with date and machine, as JSON")
    args = ap.parse_args(argv)
    steps, starts = (2_000, 1_000) if args.quick else (args.steps, args.learning_starts)
    import torch

    torch.set_num_threads(1)
    record = BenchmarkRecord("atari")
    z = zoo(steps, starts)
    print(f"bench_atari: torch {torch.__version__}, 1 thread, {os.cpu_count()} CPUs, {steps} steps "
          f"(learning from {starts}), load average at start {os.getloadavg()[0]:.2f}", flush=True)
    ratios = []
    for env_id in args.games.split(","):
        ours_s, ours_cpu, ours_eps = run_ours(env_id, z, args.seed)
        sb3_s, sb3_cpu, sb3_eps = run_sb3(env_id, z, args.seed)
        ratio, cpu_ratio = sb3_s / ours_s, sb3_cpu / ours_cpu
        ratios.append(cpu_ratio)
        record.add(game=env_id, steps=steps, learning_starts=starts,
                   bellmanrl_steps_per_s=round(steps / ours_s, 1), sb3_steps_per_s=round(steps / sb3_s, 1),
                   ratio=round(ratio, 2), bellmanrl_steps_per_cpu_s=round(steps / ours_cpu, 1),
                   sb3_steps_per_cpu_s=round(steps / sb3_cpu, 1), cpu_ratio=round(cpu_ratio, 2),
                   goal_met="yes" if cpu_ratio >= GOAL else "no")
        print(f"{env_id:16s} bellmanrl {steps / ours_s:6.1f} steps/s, {steps / ours_cpu:6.1f} per CPU s ({ours_eps} games) | "
              f"SB3 {steps / sb3_s:6.1f} steps/s, {steps / sb3_cpu:6.1f} per CPU s | ratio {ratio:.2f}x wall, "
              f"{cpu_ratio:.2f}x CPU (goal {GOAL:.0f}x: {'met' if cpu_ratio >= GOAL else 'not met'})", flush=True)
    print(f"load average at end {os.getloadavg()[0]:.2f}")
    if args.json:
        print(f"wrote {record.write(args.json)}")
    return 0 if all(r >= GOAL for r in ratios) or args.quick else 1


if __name__ == "__main__":
    sys.exit(main())
