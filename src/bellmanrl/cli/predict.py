"""``bellmanrl predict``: V per state from recorded episodes or from an environment.

Monte Carlo, TD(0), n-step TD and TD(lambda) from an episodes file (incremental or true batch
updating, from given starting values); the same plus off-policy Monte Carlo on an environment.
"""

from __future__ import annotations

from pathlib import Path

from bellmanrl.cli.common import add_env_options

ALGOS = ["mc-first-visit", "mc-every-visit", "td0", "n-step-td", "td-lambda", "off-policy-mc"]


def register(sub) -> None:
    p = sub.add_parser(
        "predict",
        help="estimate V per state from an episodes file or an environment (mc, td0, n-step-td, td-lambda, "
        "off-policy-mc)",
        description="Estimate state values from recorded episodes (--episodes-file: JSON, a list of episodes, each a "
        "list of steps [state, reward] or [state, action, reward], the reward received on leaving the state) or by "
        "running the evaluated policy on an environment (--env).",
    )
    p.add_argument("algo", choices=ALGOS)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--episodes-file", type=Path, metavar="F", help="JSON file of recorded episodes")
    src.add_argument("--env", metavar="ENV", help="an environment id or model file: run --episodes episodes on it")
    p.add_argument("--gamma", type=float, default=None, help="discount (default 1 for a file, the model's for --env)")
    p.add_argument("--alpha", type=float, default=None,
                   help="step size in (0, 1]; Monte Carlo without it averages returns, TD methods default to 0.1")
    p.add_argument("--sweeps", type=int, default=1, help="file: passes over the episodes, updating as they go")
    p.add_argument("--batch", action="store_true",
                   help="file: true batch updating (Sutton & Barto 6.3): sum the increments over all episodes, "
                   "apply, repeat to convergence")
    p.add_argument("--tol", type=float, default=1e-10, help="--batch: stop when no value changes by more than this")
    p.add_argument("--v-init", default=None, metavar="X|FILE",
                   help="starting values: a number for every state, or a JSON file {state: value} (file) / a list "
                   "of S values (--env)")
    p.add_argument("--n", type=int, default=None, help="n-step-td: steps n (default 3)")
    p.add_argument("--lambda", dest="lambda_", type=float, default=None, help="td-lambda: lambda (default 0.9)")
    p.add_argument("--online", action="store_true",
                   help="td-lambda: online TD(lambda) with eligibility traces instead of the offline lambda-return")
    p.add_argument("--trace", default="accumulating", choices=["accumulating", "replacing"],
                   help="td-lambda --online: the traces")
    weights = p.add_mutually_exclusive_group()
    weights.add_argument("--weighted", dest="importance_sampling", action="store_const", const="weighted",
                         default="weighted", help="off-policy-mc: weighted importance sampling (default)")
    weights.add_argument("--ordinary", dest="importance_sampling", action="store_const", const="ordinary",
                         help="off-policy-mc: ordinary importance sampling")
    p.add_argument("--episodes", type=int, default=1000, help="--env: episodes per seed (default 1000)")
    p.add_argument("--seeds", type=int, default=1, help="--env: independent seeds, averaged")
    p.add_argument("--seed", type=int, default=0, help="--env: base seed")
    p.add_argument("--policy", default=None, help="--env: the evaluated (target) policy as letters or digits "
                   "(default uniform random)")
    p.add_argument("--behaviour", default=None, help="--env, off-policy-mc: the behaviour policy (default uniform)")
    p.add_argument("--json", action="store_true", help="print one JSON object with V keyed by state")
    add_env_options(p)  # --env-kwarg K=V (e.g. n_states=19) and --gym-packages, for --env
    p.set_defaults(func=_run)


def _algo_name(args) -> str:
    if args.algo == "td-lambda" and args.online:
        return "td-lambda-online"
    if args.online:
        from bellmanrl.errors import ConfigError

        raise ConfigError("--online is an option of td-lambda")
    return args.algo


def _v_init(text: str | None, from_file: bool):
    """A number, or the values read from a file."""
    if text is None:
        return 0.0
    try:
        return float(text)
    except ValueError:
        pass
    path = Path(text)
    if not path.is_file():
        from bellmanrl.errors import ConfigError

        raise ConfigError(f"--v-init must be a number or an existing file, got {text!r}")
    if from_file:
        from bellmanrl.tabular.offline import load_values

        return load_values(path)
    from bellmanrl.cli.learn import load_table

    return load_table(path)


def _run(args) -> int:
    if args.env is not None:
        return _run_env(args)
    from bellmanrl.cli.common import print_json
    from bellmanrl.errors import ConfigError
    from bellmanrl.tabular.offline import load_episodes, predict_offline

    algo = _algo_name(args)
    if algo == "off-policy-mc":
        raise ConfigError("off-policy-mc needs --env: an episodes file holds no behaviour probabilities")
    if args.env_kwarg or args.gym_packages:
        raise ConfigError("--env-kwarg and --gym-packages are options of --env")
    episodes = load_episodes(args.episodes_file)
    res = predict_offline(episodes, algo, gamma=1.0 if args.gamma is None else args.gamma, alpha=args.alpha,
                          sweeps=args.sweeps, v_init=_v_init(args.v_init, True), n=args.n or 3,
                          lam=0.9 if args.lambda_ is None else args.lambda_, trace=args.trace, batch=args.batch,
                          tol=args.tol)
    if args.json:
        print_json(res.to_dict())
        return 0
    how = f"alpha {res.alpha:g}" if res.alpha is not None else "sample average"
    if res.batch:
        how += f", batch updating converged in {res.sweeps} passes"
    print(f"{res.algo} over {res.episodes} episodes ({res.steps} steps), gamma {res.gamma:g}, {how}")
    width = max(5, *(len(str(s)) for s in res.V))
    print(f"{'state':>{width}}  {'V':>9}  visits")
    for s, v in res.V.items():
        print(f"{str(s):>{width}}  {v:9.4f}  {res.visits[s]}")
    return 0


def _run_env(args) -> int:
    from bellmanrl.cli.common import parse_env_kwargs, print_json
    from bellmanrl.cli.learn import _resolve_env
    from bellmanrl.envs import model_of
    from bellmanrl.errors import ConfigError
    from bellmanrl.mdp.model import TabularMDP
    from bellmanrl.mdp.policy import parse_policy
    from bellmanrl.tabular import TabularConfig, learn

    if args.batch or args.sweeps != 1:
        raise ConfigError("--batch and --sweeps work on a recorded --episodes-file")

    algo = _algo_name(args)
    name = "off-policy-mc-prediction" if algo == "off-policy-mc" else algo
    env = _resolve_env(args.env, parse_env_kwargs(args.env_kwarg), args.gym_packages)
    found = None if isinstance(env, TabularMDP) else model_of(env)
    mdp = env if isinstance(env, TabularMDP) else (found.mdp if found is not None else None)
    params = {"episodes": args.episodes, "seed": args.seed, "importance_sampling": args.importance_sampling,
              "trace": args.trace}
    if args.gamma is not None:
        params["gamma"] = args.gamma
    if args.alpha is not None:
        params["alpha"] = args.alpha
    elif algo.startswith("mc-"):
        params["alpha_schedule"] = "1/n"
    if args.n is not None:
        params["n_step"] = args.n
    if args.lambda_ is not None:
        params["lambda_"] = args.lambda_
    initial = _v_init(args.v_init, False)
    if isinstance(initial, float):
        params["q_init"], initial = initial, None
    policies = {}
    for flag in ("policy", "behaviour"):
        text = getattr(args, flag)
        if text and text != "random":
            if mdp is None:
                raise ConfigError(f"--{flag} needs an environment with an exact model (to know its states)")
            policies[flag] = parse_policy(text, mdp)
    if "behaviour" in policies and algo != "off-policy-mc":
        raise ConfigError("--behaviour is an option of off-policy-mc")
    res = learn(name, env, TabularConfig.from_dict(params), seeds=args.seeds, policy=policies.get("policy"),
                behaviour=policies.get("behaviour"), initial=initial)
    labels = mdp.state_labels if mdp is not None and len(res.states) == mdp.n_states else res.states
    if args.json:
        out = res.to_dict()
        out["env"] = args.env
        out["V"] = {str(k): float(v) for k, v in zip(labels, res.V)}
        if res.V_target is not None:
            out["V_exact"] = {str(k): float(v) for k, v in zip(labels, res.V_target)}
        print_json(out)
        return 0
    print(res.summary())
    width = max(5, *(len(str(s)) for s in labels))
    print(f"{'state':>{width}}  {'V':>9}" + ("  exact v_pi" if res.V_target is not None else ""))
    for i, s in enumerate(labels[:40]):
        exact = f"  {res.V_target[i]:10.4f}" if res.V_target is not None else ""
        print(f"{str(s):>{width}}  {res.V[i]:9.4f}{exact}")
    if len(labels) > 40:
        print(f"... {len(labels) - 40} more states (use --json)")
    return 0
