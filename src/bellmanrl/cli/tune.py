"""``bellmanrl tune``: an Optuna study of an algorithm's hyperparameters on an environment.

Also defines the arguments ``tune`` and ``compare`` share (objective, backend, output).
"""

from __future__ import annotations

import sys
from pathlib import Path

from bellmanrl.cli.common import add_env_options


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def add_objective_arguments(p, default_seeds: int) -> None:
    """Environment, seeds, budget and fixed parameters (shared with ``compare``)."""
    p.add_argument("env", metavar="ENV", help="environment id, e.g. bellmanrl/Maintenance-v0, FrozenLake-v1, module:Env-vN")
    p.add_argument("--seeds", type=positive_int, default=default_seeds, metavar="K",
                   help=f"seeds per parameter set; the score is their mean (default {default_seeds})")
    p.add_argument("--seed", type=int, default=0, help="first seed (seeds are SEED..SEED+K-1) and sampler seed")
    p.add_argument("--episodes", type=positive_int, default=None, help="training episodes per seed (tabular)")
    add_env_options(p)
    p.add_argument("--param", action="append", default=[], metavar="K=V",
                   help="hyperparameter fixed for every run (repeatable), e.g. --param total_timesteps=20000")
    p.add_argument("--measure", choices=["auto", "exact", "return"], default="auto",
                   help="score of a seed: exact greedy-policy value (needs a model), final training return, "
                        "or auto (exact when the environment has a model)")


def add_backend_arguments(p) -> None:
    """Backend and output arguments (shared with ``compare``)."""
    p.add_argument("--backend", choices=["local", "ray"], default="local", help="local processes or Ray tasks")
    p.add_argument("--jobs", type=positive_int, default=1, metavar="J", help="work items in parallel (default 1)")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="Ray cluster to join (e.g. auto, HOST:6379, ray://HOST:10001); default: start a local instance")
    p.add_argument("--run-dir", type=Path, default=None, help="output folder (default runs/KIND-ALGO-ENV-DATE)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (a line per finished run, a status every 10 s)")


def objective_spec(args, algo):
    """The :class:`ObjectiveSpec` the shared arguments describe."""
    from bellmanrl.cli.common import parse_kwargs, typed_env_kwargs
    from bellmanrl.envs.resolve import canonical_id
    from bellmanrl.experiments.objectives import ObjectiveSpec

    packages = tuple(args.gym_packages)
    env = canonical_id(args.env, packages)  # one-line error naming close matches if unknown
    return ObjectiveSpec(
        algo=algo,
        env=env,
        env_kwargs=typed_env_kwargs(env, args.env_kwarg, packages),
        gym_packages=packages,
        seeds=args.seeds,
        base_seed=args.seed,
        episodes=args.episodes,
        fixed=parse_kwargs(args.param, flag="--param"),
        measure=args.measure,
    )


def backend_of(args):
    """The :class:`Backend` the shared arguments describe."""
    from bellmanrl.experiments.backends import Backend

    return Backend(args.backend, args.jobs, args.ray_address)


def progress_reporter(args, desc: str, total: int, unit: str):
    """The command's :class:`~bellmanrl.progress.Progress` on stderr (so ``--json`` on stdout stays one object)."""
    from bellmanrl.progress import Progress

    return Progress(desc, total=total, unit=unit, quiet=args.quiet, heartbeat=True, rate=False)


def register(sub) -> None:
    p = sub.add_parser(
        "tune",
        help="tune an algorithm's hyperparameters with Optuna (TPE, pruning, SQLite/PostgreSQL, local or Ray)",
        description="Run an Optuna study of ALGO's hyperparameters on ENV. The study lives in --storage "
        "(default: study.db in the run folder); calling again with the same storage and --study continues it.",
    )
    p.add_argument("algo", metavar="ALGO", help="algorithm (e.g. q-learning, sarsa, dqn) or module:function")
    add_objective_arguments(p, default_seeds=3)
    p.add_argument("--trials", type=int, required=True, metavar="N", help="trials to add in this call")
    p.add_argument("--space", type=Path, default=None, metavar="FILE.toml", help="search space (default: per algorithm)")
    p.add_argument("--storage", default=None, metavar="URL",
                   help="Optuna storage: sqlite:///path.db, a .db file path, or postgresql://user:pw@host/db")
    p.add_argument("--study", default=None, metavar="NAME", help="study name (default ALGO-ENV)")
    p.add_argument("--no-prune", action="store_true", help="run every trial to the end (no median pruning)")
    add_backend_arguments(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from bellmanrl.cli.common import print_json
    from bellmanrl.errors import ConfigError
    from bellmanrl.experiments.algorithms import algorithm_family, config_fields
    from bellmanrl.experiments.spaces import default_space, load_space
    from bellmanrl.experiments.tune import tune

    if args.trials < 0:
        raise ConfigError(f"--trials must be non-negative, got {args.trials}")
    family = algorithm_family(args.algo)
    spec = objective_spec(args, args.algo)
    if args.space is not None:
        space = load_space(args.space)
    elif family == "custom":
        raise ConfigError(f"{args.algo} is a custom objective: give its search space with --space FILE.toml")
    else:
        space = default_space(args.algo, config_fields(args.algo), family)
    with progress_reporter(args, f"tune {args.algo} {args.env}", args.trials, "trial") as prog:
        result = tune(
            spec,
            space,
            args.trials,
            run_dir=args.run_dir,
            storage=args.storage,
            study_name=args.study,
            backend=backend_of(args),
            seed=args.seed,
            prune=not args.no_prune,
            echo=None if prog.quiet else prog.note,
            command=["bellmanrl", *sys.argv[1:]],
            progress=prog,
        )
    if args.json:
        print_json(result.to_json())
    else:
        print(result.summary, end="")
    if result.new_trials and result.new_failed == result.new_trials:
        raise ConfigError(f"all {result.new_trials} trials of this call failed (first: {result.first_error or 'no message'})")
    return 0
