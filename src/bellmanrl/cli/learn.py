"""``bellmanrl learn ALGO ENV``: model-free tabular learning from the command line."""

from __future__ import annotations

from pathlib import Path

from bellmanrl.cli.common import add_env_options


def register(sub) -> None:
    p = sub.add_parser(
        "learn",
        help="learn Q (or V) with a tabular algorithm: q-learning, sarsa, expected-sarsa, double-q, mc-control, td0, ...",
        description="Run a model-free tabular algorithm on an environment (compiled fast path when the "
        "environment carries its exact model) and compare the result with the exact optimum.",
    )
    p.add_argument("algo", help="q-learning, sarsa, expected-sarsa, double-q, n-step-sarsa, sarsa-lambda, mc-control, "
                   "mc-exploring-starts, off-policy-mc, dyna-q, dyna-q-plus, prioritized-sweeping (control); "
                   "td0, mc-first-visit, mc-every-visit, n-step-td, td-lambda, td-lambda-online, "
                   "off-policy-mc-prediction (prediction)")
    p.add_argument("env", help="an environment id (bellmanrl/FrozenLake-v0, Taxi-v4, any Gymnasium id, module:Env-vN) "
                   "or a model file")
    p.add_argument("--episodes", type=int, default=None, help="episodes per seed (default 1000)")
    p.add_argument("--alpha", type=float, default=None, help="step size in (0, 1] (default 0.1)")
    p.add_argument("--alpha-schedule", default=None, choices=["constant", "1/n", "polynomial", "exponential", "linear"])
    p.add_argument("--gamma", type=float, default=None, help="discount (default: the model's)")
    p.add_argument("--epsilon", type=float, default=None, help="exploration probability (default 0.1)")
    p.add_argument("--epsilon-decay", type=float, default=None, help="per-episode factor of epsilon, in (0, 1]")
    p.add_argument("--epsilon-min", type=float, default=None, help="floor of a decaying epsilon")
    p.add_argument("--exploration", default=None, choices=["epsilon-greedy", "boltzmann", "ucb"])
    p.add_argument("--temperature", type=float, default=None, help="Boltzmann temperature")
    p.add_argument("--ucb-c", type=float, default=None, help="UCB bonus weight")
    p.add_argument("--q-init", type=float, default=None, help="initial action values (optimism)")
    p.add_argument("--max-steps", type=int, default=None, help="time limit per episode")
    p.add_argument("--n-step", type=int, default=None, help="n of n-step-sarsa (default 3)")
    p.add_argument("--lambda", dest="lambda_", type=float, default=None, help="trace decay of sarsa-lambda (default 0.9)")
    p.add_argument("--trace", default=None, choices=["accumulating", "replacing"],
                   help="the traces of sarsa-lambda and td-lambda --online")
    p.add_argument("--online", action="store_true",
                   help="td-lambda: online TD(lambda) with eligibility traces (td-lambda-online) instead of the "
                   "offline lambda-return")
    p.add_argument("--planning-steps", type=int, default=None,
                   help="dyna-q, dyna-q-plus, prioritized-sweeping: simulated updates per real step (default 5)")
    p.add_argument("--kappa", type=float, default=None, help="dyna-q-plus: exploration bonus weight (default 0.001)")
    p.add_argument("--theta", type=float, default=None, help="prioritized-sweeping: priority threshold (default 1e-4)")
    weights = p.add_mutually_exclusive_group()
    weights.add_argument("--weighted", dest="importance_sampling", action="store_const", const="weighted",
                         default=None, help="off-policy-mc: weighted importance sampling (the default)")
    weights.add_argument("--ordinary", dest="importance_sampling", action="store_const", const="ordinary",
                         help="off-policy-mc: ordinary importance sampling")
    p.add_argument("--q-init-file", type=Path, default=None, metavar="F",
                   help="start from this table: JSON (a list of rows, or the output of learn --json) or .npy; "
                   "(S, A) action values, or (S,) state values for a prediction algorithm")
    p.add_argument("--behaviour", default=None,
                   help="off-policy-mc-prediction: the behaviour policy as letters or digits (default uniform)")
    p.add_argument("--seeds", type=int, default=1, help="number of independent seeds")
    p.add_argument("--seed", type=int, default=None, help="base seed (seed k is SEED + k)")
    p.add_argument("--path", default="auto", choices=["auto", "fast", "generic"], help="execution path")
    p.add_argument("--track-every", type=int, default=None,
                   help="measure ||V - V*|| and the greedy policy's exact value every K episodes (default: 20 points)")
    p.add_argument("--policy", default=None, help="prediction: the evaluated policy, 'random' or letters such as LDRU...")
    add_env_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (a status line every 10 s while learning)")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png", help="save learning curve, error and policy")
    p.add_argument("--save", type=Path, default=None, metavar="DIR",
                   help="save the learned agent (Q table and config) into DIR: `bellmanrl evaluate DIR` and "
                        "QLearning.load(DIR) read it")
    p.set_defaults(func=_run)


_FIELDS = {
    "episodes": "episodes", "alpha": "alpha", "alpha_schedule": "alpha_schedule", "gamma": "gamma",
    "epsilon": "epsilon", "epsilon_decay": "epsilon_decay", "epsilon_min": "epsilon_min",
    "exploration": "exploration", "temperature": "temperature", "ucb_c": "ucb_c", "q_init": "q_init",
    "max_steps": "max_steps", "n_step": "n_step", "lambda_": "lambda_", "trace": "trace", "seed": "seed",
    "planning_steps": "planning_steps", "kappa": "kappa", "theta": "theta",
    "importance_sampling": "importance_sampling",
}


def load_table(path: Path):
    """A starting Q or V table from JSON (rows, or an object with "Q" or "V") or a .npy file."""
    import json

    import numpy as np

    from bellmanrl.errors import ModelFileError

    if str(path).lower().endswith(".npy"):
        try:
            return np.load(path, allow_pickle=False)
        except ValueError as exc:
            raise ModelFileError(f"{path}: not a NumPy array file ({exc})") from None
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    if isinstance(data, dict):
        key = "Q" if data.get("Q") is not None else "V"
        if key not in data:
            raise ModelFileError(f"{path}: a JSON object must hold a table under \"Q\" or \"V\"")
        data = data[key]
    try:
        arr = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelFileError(f"{path}: the table must be a list of numbers or a list of equal-length rows") from None
    if arr.ndim not in (1, 2):
        raise ModelFileError(f"{path}: the table must be (S,) or (S, A), got shape {arr.shape}")
    return arr


def _resolve_env(name: str, kwargs: dict, gym_packages=()):
    """An id becomes an environment (through the one door); a model file becomes its TabularMDP."""
    from bellmanrl.envs import is_file_name, make, make_mdp

    if is_file_name(name):
        return make_mdp(name, **kwargs)
    return make(name, gym_packages=gym_packages, **kwargs)


def _run(args) -> int:
    from bellmanrl.cli.common import parse_env_kwargs, print_json
    from bellmanrl.envs import model_of
    from bellmanrl.tabular import TabularConfig, algorithm_spec

    if args.plot is not None:  # before learning: an unwritable figure is refused at once
        from bellmanrl.paths import IMAGE_SUFFIXES, check_output_file

        check_output_file(args.plot, "--plot", IMAGE_SUFFIXES)
    spec = algorithm_spec(args.algo)
    if args.online:
        if spec.name not in ("td-lambda", "td-lambda-online"):
            from bellmanrl.errors import ConfigError

            raise ConfigError("--online is an option of td-lambda")
        spec = algorithm_spec("td-lambda-online")
    params = {field: getattr(args, attr) for attr, field in _FIELDS.items() if getattr(args, attr) is not None}
    config = TabularConfig.from_dict(params)
    env = _resolve_env(args.env, parse_env_kwargs(args.env_kwarg), args.gym_packages)
    from bellmanrl.mdp.model import TabularMDP

    found = None if isinstance(env, TabularMDP) else model_of(env)
    mdp = env if isinstance(env, TabularMDP) else (found.mdp if found is not None else None)
    track = args.track_every if args.track_every is not None else (max(1, config.episodes // 20) if mdp is not None else 0)
    policy = None
    if args.policy and args.policy != "random":
        if spec.kind != "prediction":
            from bellmanrl.errors import ConfigError

            raise ConfigError("--policy is for prediction algorithms (td0, mc-first-visit, n-step-td, td-lambda, ...)")
        if mdp is None:
            from bellmanrl.errors import ConfigError

            raise ConfigError("--policy needs an environment with an exact model (to know its states)")
        from bellmanrl.mdp.policy import parse_policy

        policy = parse_policy(args.policy, mdp)
    behaviour = None
    if args.behaviour:
        from bellmanrl.errors import ConfigError
        from bellmanrl.mdp.policy import parse_policy

        if mdp is None:
            raise ConfigError("--behaviour needs an environment with an exact model (to know its states)")
        behaviour = parse_policy(args.behaviour, mdp)
    initial = load_table(args.q_init_file) if args.q_init_file is not None else None
    res = _learn_watched(args, spec.name, env, config, track, policy, behaviour=behaviour, initial=initial)
    if args.save is not None:
        from bellmanrl.agents.tabular import TabularAgent
        from bellmanrl.cli.common import typed_env_kwargs
        from bellmanrl.envs import is_file_name

        kwargs = {} if is_file_name(args.env) else typed_env_kwargs(args.env, args.env_kwarg, args.gym_packages)
        TabularAgent.from_result(res, args.env, kwargs, args.gym_packages).save(args.save)
    if args.plot is not None:
        from bellmanrl.viz.curves import plot_learning_summary

        plot_learning_summary(res, args.plot, title=f"{res.algo} on {args.env}")
    if args.json:
        out = res.to_dict()
        out["env"] = args.env
        if args.plot is not None:
            out["plot"] = str(args.plot)
        if args.save is not None:
            out["saved"] = str(args.save)
        print_json(out)
        return 0
    print(res.summary())
    _print_tables(res)
    if args.plot is not None:
        print(f"figure: {args.plot}")
    if args.save is not None:
        print(f"agent saved in {args.save}: bellmanrl evaluate {args.save}")
    return 0


def _learn_watched(args, algo: str, env, config, track: int, policy, **learn_kwargs):
    """``learn`` with progress on stderr: the compiled fast path runs every episode in one call,
    so the status says how long it has run (a heartbeat), and the last line what it did."""
    from bellmanrl.progress import Progress
    from bellmanrl.tabular import learn

    with Progress(f"learn {algo} {args.env}", unit="episode", initial=None, quiet=args.quiet, heartbeat=True,
                  rate=False, delay=1.0) as prog:
        prog.update(seeds=args.seeds, episodes_per_seed=config.episodes)
        res = learn(algo, env, config, seeds=args.seeds, path=args.path, track_every=track, policy=policy,
                    **learn_kwargs)
        prog.close(int(res.returns.size), env_steps=res.env_steps, steps_per_second=round(res.steps_per_second),
                   final_return=float(res.final_returns.mean()))
    return res


def _print_tables(res) -> None:
    import numpy as np

    mdp = res.mdp
    layout = getattr(mdp, "layout", None) if mdp is not None else None
    if layout is not None and len(res.states) == mdp.n_states:
        grid = layout.to_grid(res.V)
        print("learned V:" if res.Q is not None else "estimated V:")
        for row in grid:
            print("  " + " ".join("  ####" if np.isnan(v) else f"{v:6.3f}" for v in row))
        if res.V_target is not None:
            print("exact V*:" if res.Q is not None else "exact v_pi:")
            for row in layout.to_grid(res.V_target):
                print("  " + " ".join("  ####" if np.isnan(v) else f"{v:6.3f}" for v in row))
        if res.policy is not None:
            from bellmanrl.mdp.policy import format_policy

            arrows = format_policy(res.policy, mdp.action_labels)
            cells = [[" "] * layout.cols for _ in range(layout.rows)]
            for s, (r, c) in enumerate(layout.cell_of_state):
                cells[r][c] = "." if mdp.terminal[s] else arrows[s]
            print("greedy policy:")
            for row in cells:
                print("  " + " ".join(row))
        return
    shown = min(len(res.states), 30)
    head = "state" + ("".join(f"  Q[{a}]" for a in range(res.Q.shape[1])) if res.Q is not None else "      V")
    print(head)
    named = mdp is not None and len(res.states) == mdp.n_states
    for i in range(shown):
        vals = res.Q[i] if res.Q is not None else [res.V[i]]
        name = mdp.state_labels[i] if named else res.states[i]
        print(f"{str(name):>5}" + "".join(f" {v:6.3f}" for v in vals))
    if len(res.states) > shown:
        print(f"... {len(res.states) - shown} more states (use --json)")
