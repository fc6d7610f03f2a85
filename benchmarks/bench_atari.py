"""DQN on Atari pixels, bellmanrl against Stable-Baselines3 in one run: agent steps per second.

Both libraries train DQN with rl-baselines3-zoo's Atari hyperparameters (our ``--preset zoo``:
buffer 100k, Adam 1e-4, batch 32, learning from step 100k, train every 4 steps, target every
1000, epsilon to 0.01 over 10% of training) on the same game, with the same preprocessing
(no-op starts, frame skip 4 with max-pooling, 84x84 grayscale, 4 frames stacked, clipped
rewards and lost lives for learning; SB3's ``AtariWrapper`` + ``VecFrameStack``, ours
``bellmanrl.envs.atari``), the same ALE v5 game (sticky actions 0.25, asked for with
``frameskip=1`` so that the wrappers skip), one environment, CPU, 1 torch thread each.

Two cases, both run by default, each game and library in turn:

- **zoo** (``learning_starts`` 100k, the zoo's own): 50k steps are the zoo's random-start
  phase, so they measure what a run does before its first gradient step -- the environment
  pipeline, replay writes, random actions, logging;
- **learning** (``learning_starts`` 10k, a change to the zoo on both sides): 40k of the 50k
  steps train, one gradient step of the Nature CNN every 4 steps (the same torch convolutions
  on both sides) and epsilon-greedy acting.

The clock covers what a user's training call does: ours ``dqn.train(config)`` (which builds
the environment, the networks and the replay, then trains), SB3's ``make_atari_env`` +
``VecFrameStack`` + ``DQN(...)`` + ``learn``; importing the libraries is outside it, and so is
compiling our Numba kernels, which happens once per installation: a short run in a child
process fills Numba's on-disk cache before each game (:func:`warm_cache`).

Usage::

    python benchmarks/bench_atari.py                        # both cases, Breakout and Pong, 50k steps each
    python benchmarks/bench_atari.py --cases zoo            # the zoo case only
    python benchmarks/bench_atari.py --cases learning --learning-starts 10000   # the learning case only
    python benchmarks/bench_atari.py --learning-steps 5000 --learning-starts 1000  # a shorter learning case
    python benchmarks/bench_atari.py --quick                  # 2k steps (learning from 1k): checks that it runs
    python benchmarks/bench_atari.py --cases zoo --repeats 3  # three pairs of runs a game, judged on the median

The goal is at least 2x SB3's steps per second. Each run reports agent steps per second of
wall-clock time and per second of the process's CPU time: on a shared machine the wall clock
measures the neighbours' load as much as the code, so the goal is judged on CPU time (one torch
thread each, so CPU time is the work done). Each line prints both ratios, the load average and
whether the goal was met; with ``--repeats N`` each game runs N pairs (ours, then SB3, in turn)
and the goal is judged on the pair with the median CPU ratio, since a single pair moves by 5-10%
from run to run on a shared machine. ``--json PATH`` writes the rows with date, machine and load
(``_record.py``), rewritten after each row so that an interrupted run keeps what it measured.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from _record import BenchmarkRecord

GAMES = ("ALE/Breakout-v5", "ALE/Pong-v5")
GOAL = 2.0
ZOO_STARTS = 100_000  # rl-baselines3-zoo's learning_starts for Atari DQN


def zoo(steps: int, learning_starts: int) -> dict:
    from bellmanrl.deep.registry import preset_values

    z = preset_values("dqn", GAMES[0], "zoo")
    z.update(total_timesteps=steps, learning_starts=learning_starts)
    return z


def warm_cache(env_id: str) -> float:
    """Compile bellmanrl's kernels into Numba's on-disk cache, in a child process; its seconds.

    A first run after installing (or after a kernel's source changed) compiles each compiled
    kernel once, a few seconds in all, and later runs load them from the cache. Timing that
    compile would measure the installation, not a run, so a short run in a child process fills
    the cache first; Numba's start-up in the timed process (about 0.25 s, paid by every run)
    stays inside the clock.
    """
    code = ("import torch; torch.set_num_threads(1)\n"
            "from bellmanrl.deep import dqn\n"
            "from bellmanrl.deep.registry import resolve_config\n"
            f"_, cfg = resolve_config('dqn', {env_id!r}, preset='zoo', overrides=dict(total_timesteps=200, "
            "learning_starts=100, buffer_size=1000, torch_threads=1))\n"
            "dqn.train(cfg)\n")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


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
    t0, c0 = time.perf_counter(), time.process_time()
    env = VecFrameStack(make_atari_env(env_id, n_envs=1, seed=seed, env_kwargs={"frameskip": 1}), n_stack=4)
    model = DQN("CnnPolicy", env, learning_rate=z["learning_rate"], buffer_size=z["buffer_size"],
                learning_starts=z["learning_starts"], batch_size=z["batch_size"], gamma=z["gamma"],
                target_update_interval=z["target_update_interval"], train_freq=z["train_freq"],
                gradient_steps=z["gradient_steps"], exploration_fraction=z["exploration_fraction"],
                exploration_final_eps=z["exploration_final_eps"], max_grad_norm=z["max_grad_norm"],
                seed=seed, verbose=0, device="cpu")
    model.learn(z["total_timesteps"])
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    episodes = len(model.ep_info_buffer)  # Monitor's games (up to its window of 100)
    env.close()
    del model, env  # its replay buffer (two whole stacks a transition) before the next run
    return seconds, cpu, episodes


def figures(steps: int, ours_s: float, ours_cpu: float, sb3_s: float, sb3_cpu: float) -> dict:
    """One pair of runs as a row: steps per CPU second and per second on each side, their ratios, the goal."""
    cpu_ratio = sb3_cpu / ours_cpu
    return dict(bellmanrl_steps_per_cpu_s=round(steps / ours_cpu, 1), sb3_steps_per_cpu_s=round(steps / sb3_cpu, 1),
                cpu_ratio=round(cpu_ratio, 2), bellmanrl_steps_per_s=round(steps / ours_s, 1),
                sb3_steps_per_s=round(steps / sb3_s, 1), ratio=round(sb3_s / ours_s, 2),
                goal_met="yes" if cpu_ratio >= GOAL else "no")


def case_name(learning_starts: int) -> str:
    """``zoo`` for the zoo's own learning_starts, else ``learning``."""
    return "zoo" if learning_starts == ZOO_STARTS else "learning"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--games", default=",".join(GAMES), help="comma-separated ALE ids")
    ap.add_argument("--steps", type=int, default=50_000, help="agent steps per run of the zoo case")
    ap.add_argument("--learning-steps", type=int, default=None,
                    help="agent steps per run of the learning case (default: --steps)")
    ap.add_argument("--learning-starts", type=int, default=10_000, help="where the learning case starts learning")
    ap.add_argument("--cases", default="zoo,learning", help="comma-separated: zoo (learning from 100k), learning")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=1,
                    help="pairs of runs (ours, then SB3) per game and case; the goal is judged on the median pair")
    ap.add_argument("--quick", action="store_true", help="2k steps, learning from 1k (a smoke run, figures meaningless)")
    ap.add_argument("--json", metavar="PATH", help="also write the rows, with date and machine, as JSON")
    args = ap.parse_args(argv)
    chosen = args.cases.split(",")
    if args.repeats < 1:
        ap.error(f"--repeats must be at least 1, got {args.repeats}")
    if set(chosen) - {"zoo", "learning"}:
        ap.error(f"--cases takes zoo and learning, got {args.cases!r}")
    learning_steps = args.learning_steps or args.steps
    cases = {"zoo": (args.steps, ZOO_STARTS), "learning": (learning_steps, args.learning_starts)}
    cases = [(2_000, 1_000)] if args.quick else [cases[c] for c in chosen]
    import torch

    torch.set_num_threads(1)
    record = BenchmarkRecord("atari")
    print(f"bench_atari: torch {torch.__version__}, 1 thread, {os.cpu_count()} CPUs, cases "
          f"{', '.join(f'{case_name(s)} ({n} steps, learning from {s})' for n, s in cases)}, "
          f"load average at start {os.getloadavg()[0]:.2f}", flush=True)
    ratios, warmed = [], set()
    for steps, starts in cases:
        z = zoo(steps, starts)
        gradient_steps = max(steps - starts, 0) // z["train_freq"]
        for env_id in args.games.split(","):
            if env_id not in warmed:  # once a game: the learning run compiles what both cases use
                warmed.add(env_id)
                print(f"{env_id}: Numba's cache filled in a child process ({warm_cache(env_id):.1f} s, kernels "
                      f"compiled only if the cache lacked them)", flush=True)
            pairs = []
            for repeat in range(1, args.repeats + 1):
                load = os.getloadavg()[0]
                ours_s, ours_cpu, ours_eps = run_ours(env_id, z, args.seed)
                sb3_s, sb3_cpu, sb3_eps = run_sb3(env_id, z, args.seed)
                load = round((load + os.getloadavg()[0]) / 2, 1)
                row = record.add(case=case_name(starts), game=env_id, repeat=repeat, steps=steps,
                                 learning_starts=starts, gradient_steps=gradient_steps, load=load,
                                 **figures(steps, ours_s, ours_cpu, sb3_s, sb3_cpu))
                pairs.append(row)
                print(f"{case_name(starts):8s} {env_id:16s} bellmanrl {steps / ours_s:6.1f} steps/s, {steps / ours_cpu:6.1f} "
                      f"per CPU s ({ours_eps} games) | SB3 {steps / sb3_s:6.1f} steps/s, {steps / sb3_cpu:6.1f} per CPU s | "
                      f"ratio {row['ratio']:.2f}x wall, {row['cpu_ratio']:.2f}x CPU (goal {GOAL:.0f}x: "
                      f"{'met' if row['cpu_ratio'] >= GOAL else 'not met'}) | load {load:.1f}", flush=True)
                if args.json:
                    record.write(args.json)
            if len(pairs) > 1:  # the median pair (the lower middle one of an even count) judges the goal
                mid = sorted(pairs, key=lambda r: r["cpu_ratio"])[(len(pairs) - 1) // 2]
                record.add(**{**mid, "repeat": f"median of {len(pairs)}"})
                each = ", ".join(f"{r['cpu_ratio']:.2f}x" for r in pairs)
                print(f"{case_name(starts):8s} {env_id:16s} median of {len(pairs)} pairs: {mid['cpu_ratio']:.2f}x CPU "
                      f"(goal {GOAL:.0f}x: {'met' if mid['cpu_ratio'] >= GOAL else 'not met'}); pairs {each}", flush=True)
            ratios.append(sorted(r["cpu_ratio"] for r in pairs)[(len(pairs) - 1) // 2])
    print(f"load average at end {os.getloadavg()[0]:.2f}")
    if args.json:
        print(f"wrote {record.write(args.json)}")
    return 0 if all(r >= GOAL for r in ratios) or args.quick else 1


if __name__ == "__main__":
    sys.exit(main())
