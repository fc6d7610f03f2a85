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
    p.add_argument("algo", help="q-learning, sarsa, expected-sarsa, double-q, n-step-sarsa, sarsa-lambda, mc-control (control); "
                   "td0, mc-first-visit, mc-every-visit (prediction)")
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
    p.add_argument("--trace", default=None, choices=["accumulating", "replacing"], help="sarsa-lambda's traces")
    p.add_argument("--seeds", type=int, default=1, help="number of independent seeds")
    p.add_argument("--seed", type=int, default=None, help="base seed (seed k is SEED + k)")
    p.add_argument("--path", default="auto", choices=["auto", "fast", "generic"], help="execution path")
    p.add_argument("--track-every", type=int, default=None,
                   help="measure ||V - V*|| and the greedy policy's exact value every K episodes (default: 20 points)")
    p.add_argument("--policy", default=None, help="prediction: the evaluated policy, 'random' or letters such as LDRU...")
    add_env_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png", help="save learning curve, error and policy")
    p.set_defaults(func=_run)


_FIELDS = {
    "episodes": "episodes", "alpha": "alpha", "alpha_schedule": "alpha_schedule", "gamma": "gamma",
    "epsilon": "epsilon", "epsilon_decay": "epsilon_decay", "epsilon_min": "epsilon_min",
    "exploration": "exploration", "temperature": "temperature", "ucb_c": "ucb_c", "q_init": "q_init",
    "max_steps": "max_steps", "n_step": "n_step", "lambda_": "lambda_", "trace": "trace", "seed": "seed",
}


def _resolve_env(name: str, kwargs: dict, gym_packages=()):
    """An id becomes an environment (through the one door); a model file becomes its TabularMDP."""
    from bellmanrl.envs import is_file_name, make, make_mdp

    if is_file_name(name):
        return make_mdp(name, **kwargs)
    return make(name, gym_packages=gym_packages, **kwargs)


def _run(args) -> int:
    from bellmanrl.cli.common import parse_env_kwargs, print_json
    from bellmanrl.envs import model_of
    from bellmanrl.tabular import TabularConfig, get_algorithm, learn

    spec = get_algorithm(args.algo)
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

            raise ConfigError("--policy is for prediction algorithms (td0, mc-first-visit, mc-every-visit)")
        if mdp is None:
            from bellmanrl.errors import ConfigError

            raise ConfigError("--policy needs an environment with an exact model (to know its states)")
        from bellmanrl.mdp.policy import parse_policy

        policy = parse_policy(args.policy, mdp)
    res = learn(spec.name, env, config, seeds=args.seeds, path=args.path, track_every=track, policy=policy)
    if args.plot is not None:
        from bellmanrl.viz.curves import plot_learning_summary

        plot_learning_summary(res, args.plot, title=f"{res.algo} on {args.env}")
    if args.json:
        out = res.to_dict()
        out["env"] = args.env
        if args.plot is not None:
            out["plot"] = str(args.plot)
        print_json(out)
        return 0
    print(res.summary())
    _print_tables(res)
    if args.plot is not None:
        print(f"figure: {args.plot}")
    return 0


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
    for i in range(shown):
        vals = res.Q[i] if res.Q is not None else [res.V[i]]
        print(f"{str(res.states[i]):>5}" + "".join(f" {v:6.3f}" for v in vals))
    if len(res.states) > shown:
        print(f"... {len(res.states) - shown} more states (use --json)")
