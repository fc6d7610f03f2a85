"""``bellmanrl maintenance``: compare maintenance policies, or solve the one-machine problem exactly."""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("maintenance", help="predictive maintenance with Weibull failures: compare policies, solve exactly")
    msub = p.add_subparsers(dest="maintenance_command", metavar="SUBCOMMAND")

    c = msub.add_parser("compare", help="table of policies (corrective, preventive, random, optimal, learned)")
    _config_args(c)
    c.add_argument("--multi", action="store_true", help="several machines sharing technicians (preset 'multi')")
    c.add_argument("--episodes", type=int, default=100, help="evaluation episodes per seed (default 100)")
    c.add_argument("--seeds", type=int, default=2, help="seeds: training runs per learner and episode sets (default 2)")
    c.add_argument("--train-episodes", type=int, default=None,
                   help="training episodes per learner and seed (default 3000 for one machine, 1000 for several)")
    c.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    c.add_argument("--no-learners", action="store_true", help="only the heuristics and the optimum")
    c.add_argument("--deep", action="store_true", help="add DQN and PPO rows (one machine; slow: ~1 min per seed)")
    c.add_argument("--deep-steps", type=int, default=20_000, help="environment steps per deep run (default 20000)")
    c.add_argument("--json", action="store_true", help="print one JSON object with the rows")
    c.add_argument("--quiet", action="store_true", help="no progress on stderr (a line per row, a status every 10 s)")
    c.add_argument("--plot", type=Path, default=None, help="save a bar chart (PNG) of the rows")
    c.set_defaults(func=_compare)

    s = msub.add_parser("solve", help="the exact optimum of one machine and the best age thresholds")
    _config_args(s)
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=_solve)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _config_args(p) -> None:
    p.add_argument("--config", default=None, help="preset name (single, multi) or TOML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set scales=[4,8] --set horizon=300 (repeatable)")


def _load(args, multi: bool = False):
    from bellmanrl.cli.common import parse_kwargs
    from bellmanrl.maintenance.config import load_config

    source = args.config if args.config is not None else ("multi" if multi else "single")
    return load_config(source, **parse_kwargs(args.overrides, flag="--set"))


def _compare(args) -> int:
    from bellmanrl.cli.common import print_json
    from bellmanrl.maintenance.compare import CompareSettings, compare_policies
    from bellmanrl.maintenance.report import format_table, plot_rows
    from bellmanrl.progress import Progress

    cfg = _load(args, args.multi)
    if args.multi and cfg.n_machines == 1:
        cfg = cfg.with_overrides(n_machines=2)
    train = args.train_episodes if args.train_episodes is not None else (3000 if cfg.n_machines == 1 else 1000)
    settings = CompareSettings(
        episodes=args.episodes, seeds=args.seeds, train_episodes=train, seed=args.seed, learners=not args.no_learners,
        deep=args.deep, deep_steps=args.deep_steps,
    )
    machines = f"{cfg.n_machines} machine{'s' if cfg.n_machines > 1 else ''}"
    with Progress(f"maintenance compare ({machines})", unit="row", quiet=args.quiet, heartbeat=True, rate=False) as prog:
        def echo(line: str) -> None:  # one line per finished row of the table
            prog.note(line)
            prog.update(prog.n + 1)

        result = compare_policies(cfg, settings, echo=None if prog.quiet else echo)
    if args.plot is not None:
        plot_rows(result, args.plot)
        result["plot"] = str(args.plot)
    if args.json:
        print_json(result)
    else:
        print(format_table(result))
        if args.plot is not None:
            print(f"plot: {args.plot}")
    return 0


def _solve(args) -> int:
    import numpy as np

    from bellmanrl.cli.common import print_json
    from bellmanrl.maintenance.model import build_model
    from bellmanrl.maintenance.policies import exact_start_value, optimal_policy
    from bellmanrl.maintenance.thresholds import search_thresholds

    cfg = _load(args)
    model = build_model(cfg)
    policy, res = optimal_policy(cfg)
    v = exact_start_value(model, policy)
    best = search_thresholds(cfg)
    out = {
        "n_states": model.mdp.n_states,
        "n_actions": model.mdp.n_actions,
        "gamma": cfg.gamma,
        "age_caps": list(model.caps),
        "optimal_value": v,
        "iterations": res.iterations,
        "converged": res.converged,
        "best_thresholds": list(best.thresholds),
        "best_threshold_value": best.value,
    }
    grid = _working_grid(model, policy) if cfg.n_components == 2 else None
    if args.json:
        if grid is not None:
            out["working_policy"] = grid
        print_json(out)
        return 0
    print(f"exact model: {model.mdp.n_states} states, {model.mdp.n_actions} actions, gamma {cfg.gamma}, age caps {model.caps}")
    print(f"optimum v*(s0) = {v:.6f} (value iteration, {res.iterations} sweeps, converged={res.converged})")
    print(f"best age thresholds {tuple(best.thresholds)}: v(s0) = {best.value:.6f} ({100 * best.value / v:.2f}% of the optimum)")
    if grid is not None:
        names = [c.name for c in cfg.components]
        arr = np.array(grid)
        rows = min(arr.shape[0], 10)
        cols = min(arr.shape[1], 16)
        print(f"optimal action of a working machine (rows: age of {names[0]}, columns: age of {names[1]}; "
              f". wait, 1 maintain {names[0]}, 2 maintain {names[1]}, ... ; ' ' unreachable):")
        print("      " + "".join(f"{j:3d}" for j in range(cols)))
        for i in range(rows):
            print(f"  {i:3d} " + "".join(f"{'.' if x == 0 else (' ' if x < 0 else x):>3}" for x in arr[i, :cols]))
    return 0


def _working_grid(model, policy) -> list[list[int]]:
    """The optimal action of a working, unserviced machine by component ages (-1: no such state)."""
    import numpy as np

    T = model.config.n_technicians
    grid = np.full((model.caps[0] + 1, model.caps[1] + 1), -1, dtype=int)
    for s, key in enumerate(model.states):
        if key[0] == 0:
            grid[key[1 + T + 2], key[1 + T + 3]] = int(policy[s])
    return grid.tolist()
