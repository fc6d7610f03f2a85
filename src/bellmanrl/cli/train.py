"""``bellmanrl train ALGO --env ENV_ID ...``: train a deep-RL algorithm into a run folder.

Generic over :mod:`bellmanrl.deep.registry`: every registered algorithm is trainable here.
The config is resolved as defaults < ``--preset`` (tuned when there is one) < ``--config
FILE.toml`` < ``--set key=value`` < the explicit flags (``--timesteps``, ``--seed``,
``--device``). ``--resume RUN_DIR`` continues a run from its checkpoint.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from bellmanrl.cli.common import add_env_options, parse_kwargs, print_json, typed_env_kwargs
from bellmanrl.deep.seeds import is_parent
from bellmanrl.errors import ConfigError
from bellmanrl.runs import new_run_dir


def register(subparsers) -> None:
    from bellmanrl.deep.registry import ALGORITHMS

    p = subparsers.add_parser(
        "train", help="train a deep-RL agent (dqn, ppo, a2c, ...) into a run folder",
        description="Train a deep-RL algorithm. Writes config.toml, episodes.csv, scalars.jsonl, "
                    "TensorBoard events (tb/) and checkpoint.pt into the run folder.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  bellmanrl train dqn --env CartPole-v1 --preset zoo --seed 1\n"
               "  bellmanrl train dqn --env LunarLander-v3 --timesteps 200000 --set double=true\n"
               "  bellmanrl train dqn --env CartPole-v1 --preset zoo --seeds 10\n"
               "  bellmanrl train --resume runs/dqn-CartPole-v1-s0-20261213-140000")
    p.add_argument("algo", nargs="?", metavar="ALGO", help=f"algorithm: {', '.join(ALGORITHMS)}")
    p.add_argument("--env", dest="env_id", metavar="ENV_ID",
                   help="environment id: any Gymnasium id, bellmanrl/..., module:Env-vN (default: the algorithm's)")
    add_env_options(p)
    p.add_argument("--timesteps", type=int, metavar="N", help="environment steps to train (with --resume: the new total)")
    p.add_argument("--config", metavar="FILE.toml", help="TOML file of config fields (a [config] table or top level)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="set a config field (repeatable)")
    p.add_argument("--preset", choices=["zoo", "tuned"], help="shipped hyperparameters (default: tuned if there is one)")
    p.add_argument("--seed", type=int, help="the run's seed (with --seeds K: the first of K)")
    p.add_argument("--seeds", metavar="K|LIST",
                   help="train K seeds together (seeds SEED..SEED+K-1) or a list like 0,3,7; writes RUN_DIR/seed-S/ "
                        "per seed (batched where the algorithm has train_seeds)")
    p.add_argument("--workers", default="auto", metavar="auto|N",
                   help="worker processes for --seeds (auto: 2 for K >= 2 on a machine with 2+ cores)")
    p.add_argument("--run-dir", metavar="DIR", help="run folder (default runs/ALGO-ENV-sSEED-TIME)")
    p.add_argument("--device", choices=["cpu", "cuda"], help="torch device")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its checkpoint")
    p.add_argument("--checkpoint-every", type=int, default=10_000, metavar="N", help="steps between checkpoints (0: only at the end)")
    p.add_argument("--save-replay", action="store_true", help="include the replay buffer in checkpoints (exact resume of learning)")
    p.add_argument("--no-tensorboard", action="store_true", help="do not write TensorBoard event files")
    p.add_argument("--quiet", "--no-progress", dest="quiet", action="store_true",
                   help="no progress on stderr (a bar on a terminal, a status line every 10 s otherwise)")
    p.add_argument("--overwrite", action="store_true",
                   help="start again in a --run-dir that already holds a run (its run files are replaced)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    from bellmanrl.deep.run import Run

    run_kwargs = dict(checkpoint_every=args.checkpoint_every, tensorboard=not args.no_tensorboard,
                      save_replay=args.save_replay)
    if args.checkpoint_every < 0:
        raise ConfigError(f"--checkpoint-every must be >= 0, got {args.checkpoint_every}")
    if args.resume and is_parent(args.resume) or args.seeds is not None:
        return run_seeds(args, run_kwargs)
    if args.resume:
        given = resume_flags_given(args)
        if given:
            raise ConfigError(f"--resume continues a run with its own config; drop {', '.join(given)} "
                              f"(only --timesteps may change)")
        the_run, state, module, config = Run.resume(args.resume, **run_kwargs)
        if args.timesteps is not None:
            config = replace(config, total_timesteps=args.timesteps)
            the_run.config = config
        if int(state["step"]) >= config.total_timesteps:
            the_run.close()
            raise ConfigError(f"run {args.resume} is already at step {state['step']} of {config.total_timesteps}; "
                              f"pass --timesteps N with a larger N to train further")
        result = module.train(config, the_run, resume_state=state, progress=not args.quiet)
    else:
        module, config = resolve_from_args(args)
        run_dir = Path(args.run_dir) if args.run_dir else new_run_dir(module.NAME, config.env_id, f"s{config.seed}", create=False)
        the_run = Run(run_dir, algo=module.NAME, config=config, overwrite=args.overwrite, **run_kwargs)
        result = module.train(config, the_run, progress=not args.quiet)
    summary = {
        "algo": module.NAME, "env_id": config.env_id, "steps": result.steps, "episodes": int(result.episode_returns.size),
        "mean_return_last_20": result.mean_return(20), "seconds": round(result.seconds, 2),
        "stop_reason": result.stop_reason, "run_dir": str(result.run_dir),
    }
    if result.state is not None:
        from bellmanrl.deep.evaluation import exact_report

        exact = exact_report(module.make_policy(result.state, config), config)
        if exact is not None:
            exact.pop("policy")
            summary["exact"] = exact
    if args.json:
        print_json(summary)
    else:
        print(f"trained {module.NAME} on {config.env_id}: {result.steps} steps, {summary['episodes']} episodes, "
              f"mean return of the last 20 {summary['mean_return_last_20']:.1f}, {result.seconds:.1f} s")
        if "exact" in summary:
            print(exact_line(summary["exact"]))
        if result.stop_reason != "done":
            print(f"stopped early: {result.stop_reason}")
        print(f"run folder: {result.run_dir}")
        print(f"next: bellmanrl evaluate {result.run_dir}   |   bellmanrl plot {result.run_dir}")
    return 0 if result.stop_reason == "done" else 1


def resume_flags_given(args) -> list[str]:
    """The flags a resume may not change (it continues with the run's own config)."""
    return [flag for flag, v in (("ALGO", args.algo), ("--env", args.env_id), ("--config", args.config),
                                 ("--set", args.set), ("--preset", args.preset), ("--seed", args.seed),
                                 ("--seeds", args.seeds), ("--run-dir", args.run_dir), ("--device", args.device),
                                 ("--env-kwarg", args.env_kwarg), ("--gym-packages", args.gym_packages),
                                 ("--overwrite", args.overwrite)) if v]


def resolve_from_args(args):
    """``(module, config)`` from ALGO and the config flags (defaults < preset < file < --set < flags)."""
    from bellmanrl.deep.envs import check_env_id
    from bellmanrl.deep.registry import resolve_config
    from bellmanrl.envs.resolve import canonical_id

    if not args.algo:
        raise ConfigError("train needs ALGO (e.g. 'bellmanrl train dqn --env CartPole-v1') or --resume RUN_DIR")
    overrides = parse_kwargs(args.set, flag="--set")
    for key, value in (("total_timesteps", args.timesteps), ("seed", args.seed), ("device", args.device)):
        if value is not None:
            overrides[key] = value
    if args.gym_packages:
        overrides["gym_packages"] = list(args.gym_packages)
    packages = overrides.get("gym_packages") or ()
    env_id = canonical_id(args.env_id, packages) if args.env_id else None
    if args.env_kwarg:
        if env_id is None:
            raise ConfigError("--env-kwarg needs --env ENV_ID")
        overrides["env_kwargs"] = typed_env_kwargs(env_id, args.env_kwarg, packages)
    module, config = resolve_config(args.algo, env_id, preset=args.preset,
                                    config_file=args.config, overrides=overrides)
    check_env_id(config.env_id, config.gym_packages)
    return module, config


def run_seeds(args, run_kwargs: dict) -> int:
    """``train --seeds K`` and ``train --resume PARENT``: every seed in its own ``seed-S/`` folder."""
    from bellmanrl.deep import seeds as seeds_mod

    done: list[int] = []
    if args.resume:
        given = resume_flags_given(args)
        if given:
            raise ConfigError(f"--resume continues the seeds with their own config; drop {', '.join(given)} "
                              f"(only --timesteps and --workers may change)")
        parent = Path(args.resume)
        module, configs, runs, states, done = seeds_mod.resume_runs(parent, args.timesteps, **run_kwargs)
        if not configs:
            raise ConfigError(f"every seed of {parent} is already at its total; pass --timesteps N with a larger N "
                              f"to train further")
    else:
        seeds = seeds_mod.parse_seeds(args.seeds, args.seed if args.seed is not None else 0)
        module, config = resolve_from_args(args)
        configs = seeds_mod.seed_configs(config, seeds)
        tag = f"s{seeds[0]}-{len(seeds)}seeds" if len(seeds) > 1 else f"s{seeds[0]}"
        parent = Path(args.run_dir) if args.run_dir else new_run_dir(module.NAME, config.env_id, tag, create=False)
        runs = seeds_mod.prepare_runs(parent, module.NAME, configs, overwrite=args.overwrite, **run_kwargs)
        states = None
    workers = seeds_mod.resolve_workers(args.workers, len(configs))
    results = seeds_mod.train_many(module, configs, runs, resume_states=states, progress=not args.quiet,
                                   workers=workers)
    per_seed = [{"seed": c.seed, "steps": r.steps, "episodes": int(r.episode_returns.size),
                 "mean_return_last_20": r.mean_return(20), "seconds": round(r.seconds, 2),
                 "stop_reason": r.stop_reason, "run_dir": str(r.run_dir)} for c, r in zip(configs, results)]
    summary = {"algo": module.NAME, "env_id": configs[0].env_id, "seeds": [c.seed for c in configs],
               "already_done": done, "workers": workers, "train_seeds": hasattr(module, "train_seeds"),
               "run_dir": str(parent), "per_seed": per_seed}
    if args.json:
        print_json(summary)
    else:
        how = f"{module.NAME}.train_seeds" if summary["train_seeds"] else "seed after seed"
        print(f"trained {module.NAME} on {configs[0].env_id}: {len(configs)} seeds ({workers} "
              f"worker{'s' if workers > 1 else ''}, {how})")
        for row in per_seed:
            stop = "" if row["stop_reason"] == "done" else f"  stopped early: {row['stop_reason']}"
            print(f"  seed {row['seed']}: {row['steps']} steps, {row['episodes']} episodes, mean return of the "
                  f"last 20 {row['mean_return_last_20']:.1f}, {row['seconds']:.1f} s{stop}")
        if done:
            print(f"  already at their total: seeds {', '.join(map(str, done))}")
        print(f"run folder: {parent} (one seed-S/ folder per seed)")
        print(f"next: bellmanrl evaluate {parent}   |   bellmanrl plot {parent}")
    return 0 if all(r.stop_reason == "done" for r in results) else 1


def exact_line(exact: dict) -> str:
    """One line on the exact value of the trained greedy policy against the optimum."""
    share = f" ({100 * exact['share']:.1f}% of it)" if exact.get("share") is not None else ""
    return (f"greedy policy's exact start value {exact['value']:.4f}, optimum {exact['optimal']:.4f}{share}, "
            f"gamma {exact['gamma']:g}")
