"""``bellmanrl evaluate RUN_DIR``: mean, std and 95% interval of a trained policy's return."""

from __future__ import annotations

from bellmanrl.cli.common import add_env_options, parse_env_kwargs, print_json


def register(subparsers) -> None:
    p = subparsers.add_parser("evaluate", help="evaluate a trained run's policy",
                              description="Run the policy of RUN_DIR's checkpoint for N episodes (seeds "
                                          "config.seed+10000 onward unless --seed) and report the return. "
                                          "On a folder of seeds (train --seeds) every seed is evaluated and the "
                                          "mean over seeds is reported with a 95%% t interval.")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--episodes", type=int, default=20, metavar="N", help="episodes (default 20)")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the deterministic (greedy) ones")
    p.add_argument("--seed", type=int, help="seed of the first evaluation episode")
    add_env_options(p)
    p.add_argument("--json", action="store_true", help="print mean, std, ci95 and returns as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from bellmanrl.deep.evaluation import evaluate

    from pathlib import Path

    from bellmanrl.agents.tabular import AGENT_NAME, TabularAgent

    from bellmanrl.deep.seeds import evaluate_seeds, is_parent

    if is_parent(args.run_dir):  # a folder of seeds written by `train --seeds`
        out = evaluate_seeds(args.run_dir, episodes=args.episodes, deterministic=not args.stochastic, seed=args.seed,
                             env_kwargs=parse_env_kwargs(args.env_kwarg), gym_packages=args.gym_packages)
        if args.json:
            print_json(out)
            return 0
        mode = "deterministic" if out["deterministic"] else "stochastic"
        print(f"{out['algo']} on {out['env_id']}, {len(out['seeds'])} seeds, {out['episodes']} {mode} episodes each:")
        for o in out["per_seed"]:
            lo, hi = o["ci95"]
            print(f"  seed {o['seed']}: mean return {o['mean']:.2f}  std {o['std']:.2f}  [{lo:.2f}, {hi:.2f}]  "
                  f"(checkpoint at step {o['step']})")
        lo, hi = out["ci95"]
        print(f"  mean over seeds {out['mean']:.2f}  {out['interval']} interval [{lo:.2f}, {hi:.2f}]")
        return 0
    if (Path(args.run_dir) / AGENT_NAME).is_file():  # a tabular agent saved by `learn --save` or agent.save
        agent = TabularAgent.load(args.run_dir)
        out = agent.evaluate(episodes=args.episodes, deterministic=not args.stochastic, seed=args.seed)
        out.setdefault("algo", agent.algo)
        out.setdefault("env_id", agent.env if isinstance(agent.env, str) else type(agent.env).__name__)
        out.setdefault("step", agent.episodes_done)
    else:
        out = evaluate(args.run_dir, episodes=args.episodes, deterministic=not args.stochastic, seed=args.seed,
                       env_kwargs=parse_env_kwargs(args.env_kwarg), gym_packages=args.gym_packages)
    if args.json:
        print_json(out)
    else:
        lo, hi = out["ci95"]
        mode = "deterministic" if out["deterministic"] else "stochastic"
        print(f"{out['algo']} on {out['env_id']} (checkpoint at step {out['step']}), {out['episodes']} {mode} episodes:")
        print(f"  mean return {out['mean']:.2f}  std {out['std']:.2f}  95% interval of the mean [{lo:.2f}, {hi:.2f}]")
        if "exact" in out:
            from bellmanrl.cli.train import exact_line

            print("  " + exact_line(out["exact"]))
    return 0
