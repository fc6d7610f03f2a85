"""bellmanrl deep RL against Stable-Baselines3, side by side in one run.

Cases (rl-baselines3-zoo hyperparameters for both libraries, same env and step count):

* ``dqn-cartpole``  DQN, CartPole-v1, 50k steps
* ``ppo-cartpole``  PPO, CartPole-v1, 100k steps (rows from ``benchmarks/bench_deep_ppo.py: run``)
* ``dqn-lunar``     DQN, LunarLander-v3, 100k steps

For each case and seed: wall-clock training time of each library (imports and env creation
outside the clock), the ratio SB3 / bellmanrl, and the deterministic evaluation return over
20 episodes (the same episode seeds 10_000.. for both). Torch threads are set to the same count
for both (``--threads``, default 1: fastest for these small networks on CPU). The two libraries
alternate seed by seed so that a change in machine load hits both.
SB3 runs in its default float mode (denormals kept) while bellmanrl's training turns the CPU's
flush-to-zero mode on itself; ``--sb3-flush-denormals`` runs SB3 with it on as well.

Usage::

    python benchmarks/bench_deep.py                      # everything, seeds 0,1,2
    python benchmarks/bench_deep.py --only dqn-cartpole --seeds 0
    python benchmarks/bench_deep.py --quick              # tiny budgets: checks that it runs

Rows are printed as they finish; ``--json PATH`` also writes them, with date and machine (``_record.py``).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path

import numpy as np

from _record import BenchmarkRecord

ROOT = Path(__file__).resolve().parent
EVAL_SEED = 10_000

DQN_CASES = {
    "dqn-cartpole": ("CartPole-v1", 50_000),
    "dqn-lunar": ("LunarLander-v3", 100_000),
}


def _evaluate(act, env_id: str, episodes: int) -> float:
    from bellmanrl.deep.evaluation import run_episodes

    rets, _ = run_episodes(act, env_id, episodes, EVAL_SEED, deterministic=True)
    return float(np.mean(rets))


def run_ours(algo: str, env_id: str, steps: int, seed: int, episodes: int) -> tuple[float, float]:
    """Train our ``algo`` with its zoo preset for ``steps`` (timed) and evaluate it greedily on the shared episode seeds."""
    from bellmanrl.deep.registry import resolve_config

    module, cfg = resolve_config(algo, env_id, preset="zoo", overrides={"seed": seed, "total_timesteps": steps})
    t0 = time.perf_counter()
    res = module.train(cfg)
    seconds = time.perf_counter() - t0
    return seconds, _evaluate(module.make_policy(res.state, cfg), env_id, episodes)


def sb3_dqn(env_id: str, seed: int):
    """Stable-Baselines3's DQN with rl-baselines3-zoo's hyperparameters for ``env_id`` (our ``zoo`` preset)."""
    import gymnasium as gym
    from stable_baselines3 import DQN

    from bellmanrl.deep.registry import preset_values

    z = preset_values("dqn", env_id, "zoo")
    return DQN("MlpPolicy", gym.make(env_id), **sb3_q_kwargs(z), policy_kwargs={"net_arch": list(z["hidden"])},
               seed=seed, verbose=0, device="cpu")


def sb3_q_kwargs(z: dict) -> dict:
    """The keyword arguments of SB3's DQN (and sb3-contrib's QRDQN) from one of our zoo tables.

    Our field names are SB3's, so most pass through; ``max_grad_norm`` is passed only where the
    table sets it (<= 0 is our "no clipping", SB3's None).
    """
    names = ("learning_rate", "batch_size", "buffer_size", "learning_starts", "gamma", "target_update_interval",
             "train_freq", "gradient_steps", "exploration_fraction", "exploration_final_eps")
    kwargs = {k: z[k] for k in names}
    if "max_grad_norm" in z:
        kwargs["max_grad_norm"] = z["max_grad_norm"] if z["max_grad_norm"] > 0 else None
    return kwargs


def learn_and_evaluate_sb3(model, env_id: str, steps: int, episodes: int) -> tuple[float, float]:
    """Train an SB3 model for ``steps`` (timed) and evaluate it greedily on the shared episode seeds."""
    t0 = time.perf_counter()
    model.learn(steps)
    seconds = time.perf_counter() - t0

    def act(obs, deterministic=True):
        return model.predict(obs, deterministic=deterministic)[0]

    return seconds, _evaluate(act, env_id, episodes)


def run_sb3_dqn(env_id: str, steps: int, seed: int, episodes: int, flush_denormals: bool = False) -> tuple[float, float]:
    import torch

    torch.set_flush_denormal(flush_denormals)  # SB3's default (off) unless asked; ours turns it on itself
    return learn_and_evaluate_sb3(sb3_dqn(env_id, seed), env_id, steps, episodes)


def warm_up() -> None:
    """Pay one-off costs (lazy imports, first-call kernel setup) of both libraries outside the clocks."""
    import gymnasium as gym
    from stable_baselines3 import DQN

    from bellmanrl.deep import dqn

    dqn.train(dqn.Config(env_id="CartPole-v1", total_timesteps=400, learning_starts=100, train_freq=4, hidden=(256, 256)))
    DQN("MlpPolicy", gym.make("CartPole-v1"), learning_starts=100, verbose=0, device="cpu",
        policy_kwargs={"net_arch": [256, 256]}).learn(400)


def _ppo_rows(seeds: list[int], quick: bool, sb3_flush_denormals: bool) -> list[dict]:
    path = ROOT / "bench_deep_ppo.py"
    if not path.is_file():
        print("ppo-cartpole: benchmarks/bench_deep_ppo.py not found; skipped", flush=True)
        return []
    spec = importlib.util.spec_from_file_location("bench_deep_ppo", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return list(mod.run(seeds, quick, sb3_flush_denormals=sb3_flush_denormals))


def _print_row(row: dict) -> None:
    print(f"{row['case']:<14} seed {row['seed']}  bellmanrl {row['ours_s']:7.1f} s  eval {row['ours_eval']:7.1f}   |   "
          f"SB3 {row['sb3_s']:7.1f} s  eval {row['sb3_eval']:7.1f}   |   ratio {row['sb3_s'] / row['ours_s']:.2f}x",
          flush=True)


def add_peer_options(ap: argparse.ArgumentParser, seeds: str, peer: str = "SB3") -> None:
    """The options every bellmanrl-against-``peer`` benchmark takes, with the same meanings."""
    ap.add_argument("--seeds", default=seeds, help="comma-separated seeds")
    ap.add_argument("--threads", type=int, default=1, help="torch threads for both libraries")
    ap.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    ap.add_argument("--quick", action="store_true", help="tiny budgets (a smoke run, figures meaningless)")
    ap.add_argument("--sb3-flush-denormals", action="store_true",
                    help=f"run {peer} with flush-to-zero on too (bellmanrl turns it on; {peer}'s default is off)")
    ap.add_argument("--json", metavar="PATH", help="also write the rows, with date and machine, as JSON (benchmarks/_record.py)")


def summarize(rows: list[dict]) -> None:
    """Per case: mean time of each library, ratio of the means, mean evaluations."""
    print("\nsummary (means over seeds)")
    for case in dict.fromkeys(r["case"] for r in rows):
        rs = [r for r in rows if r["case"] == case]
        ours = np.mean([r["ours_s"] for r in rs])
        sb3 = np.mean([r["sb3_s"] for r in rs])
        print(f"  {case:<14} {len(rs)} seed(s): bellmanrl {ours:.1f} s (eval {np.mean([r['ours_eval'] for r in rs]):.1f})"
              f"  SB3 {sb3:.1f} s (eval {np.mean([r['sb3_eval'] for r in rs]):.1f})  ratio {sb3 / ours:.2f}x")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default="dqn-cartpole,ppo-cartpole,dqn-lunar", help="comma-separated cases")
    add_peer_options(ap, seeds="0,1,2")
    args = ap.parse_args(argv)
    record = BenchmarkRecord("bench_deep")
    import torch

    torch.set_num_threads(args.threads)
    seeds = [int(s) for s in args.seeds.split(",")]
    cases = [c.strip() for c in args.only.split(",") if c.strip()]
    unknown = set(cases) - set(DQN_CASES) - {"ppo-cartpole"}
    if unknown:
        ap.error(f"unknown case(s) {', '.join(sorted(unknown))}")
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    print(f"bench_deep: torch {torch.__version__}, {torch.get_num_threads()} thread(s), {os.cpu_count()} CPUs, "
          f"load average at start {load:.2f}, SB3 flush-to-zero {'on' if args.sb3_flush_denormals else 'off (its default)'}",
          flush=True)
    warm_up()
    rows: list[dict] = []
    episodes = 3 if args.quick else args.episodes
    for case in cases:
        if case == "ppo-cartpole":
            ppo = _ppo_rows(seeds, args.quick, args.sb3_flush_denormals)
            for row in ppo:
                _print_row(row)
            rows += ppo
            continue
        env_id, steps = DQN_CASES[case]
        if args.quick:
            steps = 2_000
        for seed in seeds:
            ours_s, ours_eval = run_ours("dqn", env_id, steps, seed, episodes)
            sb3_s, sb3_eval = run_sb3_dqn(env_id, steps, seed, episodes, args.sb3_flush_denormals)
            row = {"case": case, "env_id": env_id, "steps": steps, "seed": seed, "ours_s": ours_s, "sb3_s": sb3_s,
                   "ours_eval": ours_eval, "sb3_eval": sb3_eval, "threads": args.threads,
                   "sb3_flush_denormals": args.sb3_flush_denormals, "ratio": round(sb3_s / ours_s, 2)}
            _print_row(row)
            rows.append(row)
    if rows:
        summarize(rows)
    try:
        print(f"load average at end {os.getloadavg()[0]:.2f}")
    except OSError:
        pass
    if args.json:
        record.rows = rows
        print(f"wrote {record.write(args.json)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
