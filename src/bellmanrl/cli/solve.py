"""``bellmanrl solve ENV``: plan on an exact model, or on a model estimated from data, or evaluate a policy.

Solvers: value, policy and modified policy iteration, linear programming (discounted);
finite-horizon backward induction (``--horizon N``); relative value iteration and
average-reward policy iteration (undiscounted average reward). ``--from-samples N`` and
``--from-episodes FILE`` first estimate the model from data (counts), solve the estimate,
and report how its greedy policy does on ENV's true model.

Exit status: 0 when the solver converged, 1 when it stopped without reaching the asked
accuracy (the result is still printed, marked NOT converged), 2 for a user error (one line).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bellmanrl.cli.common import add_env_options
from bellmanrl.mdp.tables import policy_table, value_table

ALGOS = ("value-iteration", "policy-iteration", "modified-policy-iteration", "linear-programming", "finite-horizon",
         "relative-value-iteration", "average-policy-iteration", "evaluate")
#: The undiscounted average-reward solvers.
AVERAGE_ALGOS = ("relative-value-iteration", "average-policy-iteration")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "solve",
        help="solve an environment's exact model by dynamic programming, or evaluate a policy",
        description="Plan on the exact model of ENV (a registered id such as bellmanrl/FrozenLake-v0, or a model "
                    "file .json/.toml/.npz). Grids print as a value grid and a policy of arrows.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
               "  bellmanrl solve bellmanrl/FrozenLake-v0 --algo policy-iteration --gamma 0.99\n"
               "  bellmanrl solve bellmanrl/SuttonGrid4x4-v0 --algo evaluate --policy random --show-k 1,2,3\n"
               "  bellmanrl solve bellmanrl/FrozenLake-v0 --gamma 1 --algo evaluate --policy 'RLDU L.R. UDU. .RD.'\n"
               "  bellmanrl solve model.toml --algo finite-horizon --horizon 3\n"
               "  bellmanrl solve model.toml --algo relative-value-iteration\n"
               "  bellmanrl solve bellmanrl/FrozenLake-v0 --gamma 0.99 --from-samples 100 --seed 0\n"
               "  bellmanrl solve model.toml --json",
    )
    p.add_argument("env", metavar="ENV", help="environment id (bellmanrl's, Gymnasium toy text such as Taxi-v4, "
                   "module:Env-vN) or model file")
    p.add_argument("--algo", choices=ALGOS, default="value-iteration", help="solver (default value-iteration)")
    p.add_argument("--policy", metavar="POLICY",
                   help="policy to evaluate (and start policy of policy-iteration): 'random', arrows/letters "
                        "such as 'LDRU...' (one per state, row by row), or a policy file")
    p.add_argument("--gamma", type=float, metavar="G", help="discount in [0, 1] (default: the model's)")
    p.add_argument("--theta", type=float, metavar="T",
                   help="accuracy: evaluation's threshold (default 1e-8), the optimality solvers' epsilon (default 1e-6)")
    add_env_options(p)
    p.add_argument("--method", metavar="M",
                   help="sweep: jacobi|gauss-seidel (value iteration), synchronous|in-place (evaluate), "
                        "auto|direct|krylov (policy iteration's evaluation)")
    p.add_argument("--m", type=int, default=10, metavar="M", help="partial evaluation sweeps of modified policy iteration")
    p.add_argument("--max-iter", type=int, metavar="N", help="iteration budget")
    p.add_argument("--show-k", metavar="K,...",
                   help="also print v_k for these k (evaluate, value-iteration; finite-horizon: k stages to go), e.g. 1,2,3")
    p.add_argument("--horizon", type=int, metavar="N", help="number of stages of --algo finite-horizon")
    p.add_argument("--terminal-reward", metavar="H0,H1,...",
                   help="finite-horizon: values at the end of the horizon, one per state (default 0)")
    p.add_argument("--tau", type=float, default=1.0, metavar="T",
                   help="relative-value-iteration: aperiodicity transform P' = tau P + (1 - tau) I (default 1)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--from-samples", type=int, metavar="N",
                     help="estimate the model from N sampled transitions per (s, a) of ENV, solve the estimate, "
                          "and report its greedy policy on ENV")
    src.add_argument("--from-episodes", type=Path, metavar="FILE",
                     help="estimate the model from an episodes file ([state, action, reward] steps) on ENV's "
                          "states and actions, solve it, and report its greedy policy on ENV")
    p.add_argument("--seed", type=int, default=0, help="seed of --from-samples (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (a status line every 10 s on long solves)")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="save the value heatmap with arrows and the residual curve")
    p.set_defaults(func=run)


def load_mdp(env: str, env_kwargs: list[str], gamma: float | None, gym_packages=()):
    """The model of ENV with its kwargs (typed from its signature), discount replaced if asked."""
    from bellmanrl.cli.common import parse_env_kwargs
    from bellmanrl.envs import make_mdp
    from bellmanrl.mdp import validate_gamma

    mdp = make_mdp(env, gym_packages=gym_packages, **parse_env_kwargs(env_kwargs))
    if gamma is not None:
        mdp = mdp.with_gamma(validate_gamma(gamma))
    return mdp


def resolve_policy(text: str, mdp) -> np.ndarray:
    """``random``, a policy file, or arrows/letters typed on the command line."""
    from bellmanrl.mdp import parse_policy, uniform_random

    if text.strip().lower() == "random":
        return uniform_random(mdp.n_states, mdp.n_actions)
    path = Path(text)
    if path.suffix and path.is_file():
        from bellmanrl.mdp.io import load_policy

        return load_policy(path, mdp)
    return parse_policy(text, mdp)


def _ks(text: str | None) -> list[int]:
    from bellmanrl.errors import ConfigError

    if not text:
        return []
    try:
        ks = [int(x) for x in text.replace(" ", "").split(",") if x]
    except ValueError:
        raise ConfigError(f"--show-k expects integers separated by commas, got {text!r}") from None
    if any(k < 0 for k in ks):
        raise ConfigError(f"--show-k values must be >= 0, got {text!r}")
    return ks


def solve(args, mdp, callback=None):
    """Run the chosen solver on ``mdp``; return the SolverResult (``callback(iteration, residual)``: progress)."""
    from bellmanrl.errors import ConfigError
    from bellmanrl.planning import evaluate_policy, modified_policy_iteration, policy_iteration, value_iteration

    history = bool(_ks(args.show_k))
    kw = {} if args.max_iter is None else {"max_iter": args.max_iter}
    if args.algo == "evaluate":
        policy = resolve_policy(args.policy or "random", mdp)
        return evaluate_policy(mdp, policy, theta=1e-8 if args.theta is None else args.theta,
                               method=args.method or "synchronous", return_history=history, callback=callback, **kw)
    if args.horizon is not None and args.algo != "finite-horizon":
        raise ConfigError("--horizon is used by --algo finite-horizon")
    if args.algo == "finite-horizon":
        return _finite_horizon(args, mdp)
    if args.algo in AVERAGE_ALGOS:
        return _average(args, mdp, kw)
    eps = 1e-6 if args.theta is None else args.theta
    if args.algo == "linear-programming":
        if args.policy or args.method or history:
            raise ConfigError("--policy, --method and --show-k do not apply to linear-programming")
        from bellmanrl.planning import linear_programming

        return linear_programming(mdp, epsilon=eps)
    if args.algo == "value-iteration":
        if args.policy:
            raise ConfigError("--policy is used by --algo evaluate and policy-iteration, not value-iteration")
        return value_iteration(mdp, epsilon=eps, method=args.method or "jacobi", return_history=history,
                               callback=callback, **kw)
    if history:
        raise ConfigError("--show-k needs --algo evaluate or value-iteration (the v_k sequence)")
    if args.algo == "policy-iteration":
        start = None
        if args.policy:
            start = resolve_policy(args.policy, mdp)
            if start.ndim != 1:
                raise ConfigError("policy iteration starts from a deterministic policy (one action per state)")
        return policy_iteration(mdp, policy0=start, epsilon=eps, evaluation=args.method or "auto", callback=callback,
                                **kw)
    if args.policy:
        raise ConfigError("--policy is used by --algo evaluate and policy-iteration, not modified-policy-iteration")
    if args.method:
        raise ConfigError("--method does not apply to modified-policy-iteration")
    return modified_policy_iteration(mdp, m=args.m, epsilon=eps, callback=callback, **kw)


def _finite_horizon(args, mdp):
    from bellmanrl.errors import ConfigError
    from bellmanrl.planning import finite_horizon

    if args.horizon is None:
        raise ConfigError("--algo finite-horizon needs --horizon N (the number of stages)")
    if args.policy or args.method:
        raise ConfigError("--policy and --method do not apply to finite-horizon")
    h = None
    if args.terminal_reward:
        try:
            h = [float(x) for x in args.terminal_reward.split(",")]
        except ValueError:
            raise ConfigError(f"--terminal-reward expects numbers separated by commas, got {args.terminal_reward!r}") from None
    return finite_horizon(mdp, args.horizon, h=h)


def _average(args, mdp, kw):
    from bellmanrl.errors import ConfigError
    from bellmanrl.planning import average_policy_iteration, relative_value_iteration

    if args.method or args.show_k:
        raise ConfigError(f"--method and --show-k do not apply to {args.algo}")
    eps = 1e-8 if args.theta is None else args.theta
    if args.algo == "relative-value-iteration":
        if args.policy:
            raise ConfigError("--policy is used by --algo evaluate, policy-iteration and average-policy-iteration")
        return relative_value_iteration(mdp, epsilon=eps, tau=args.tau, **kw)
    start = resolve_policy(args.policy, mdp) if args.policy else None
    if start is not None and start.ndim != 1:
        raise ConfigError("average-reward policy iteration starts from a deterministic policy (one action per state)")
    return average_policy_iteration(mdp, policy0=start, epsilon=eps, **kw)


def estimate(args, true_mdp):
    """The model estimated from --from-samples or --from-episodes on ENV's state and action space."""
    from bellmanrl.planning.model_estimation import estimate_from_episodes, estimate_from_samples

    if args.from_samples is not None:
        return estimate_from_samples(true_mdp, args.from_samples, seed=args.seed)
    from bellmanrl.tabular.offline import load_episodes

    return estimate_from_episodes(load_episodes(args.from_episodes), true_mdp, source=str(args.from_episodes))


def run(args) -> int:
    from bellmanrl.cli.common import print_json

    if args.plot is not None:
        from bellmanrl.paths import IMAGE_SUFFIXES, check_output_file

        check_output_file(args.plot, "--plot", IMAGE_SUFFIXES)
    mdp = load_mdp(args.env, args.env_kwarg, args.gamma, args.gym_packages)
    ks = _ks(args.show_k)
    est = comparison = None
    if args.from_samples is not None or args.from_episodes is not None:
        from bellmanrl.planning.model_estimation import compare_on_true_model

        true_mdp, est = mdp, estimate(args, mdp)
        mdp = est.mdp
    res = _solve_watched(args, mdp)
    if est is not None:
        comparison = compare_on_true_model(res.policy, true_mdp)
    if args.plot is not None:
        _plot(mdp, res, args.plot)
    if args.json:
        out = res.to_dict()
        out.update(env=args.env, n_states=mdp.n_states, n_actions=mdp.n_actions,
                   state_labels=list(mdp.state_labels), action_labels=list(mdp.action_labels))
        if ks:
            out["v_k"] = {str(k): res.history[k] for k in ks if k < len(res.history)}
        if est is not None:
            out["estimate"] = {"source": est.source, "transitions": est.n_transitions, "visits": est.counts,
                               "unvisited": int(est.unvisited.sum())}
            out["on_true_model"] = comparison
        if args.plot is not None:
            out["plot"] = str(args.plot)
        print_json(out)
    else:
        if est is not None:
            print(est.summary())
        print(render(mdp, res, ks))
        if comparison is not None:
            print(render_comparison(comparison))
        if args.plot is not None:
            print(f"figure: {args.plot}")
    return 0 if res.converged else 1


def _solve_watched(args, mdp):
    """:func:`solve` with progress on stderr: iterations and residual, a line every few seconds on long solves."""
    from bellmanrl.progress import Progress

    with Progress(f"solve {args.algo} {args.env}", unit="iteration", initial=None,
                  quiet=args.quiet, heartbeat=True, delay=1.0) as prog:
        res = solve(args, mdp, callback=None if prog.quiet else (lambda k, r: prog.update(k, residual=r)))
        prog.close(res.iterations, **({} if res.residual is None else {"residual": res.residual}))
    return res


def render_comparison(c: dict) -> str:
    """How the estimate's greedy policy does on the true model, in two lines."""
    if "improper" in c:
        return (f"on the true model: the greedy policy of the estimate is improper ({c['improper']}); "
                f"V*(start) = {c['start_optimum']:.6f}")
    return (f"on the true model: greedy policy of the estimate V_pi(start) = {c['start_value']:.6f}, "
            f"optimum V*(start) = {c['start_optimum']:.6f}, max_s V*(s) - V_pi(s) = {c['max_gap']:.3g}")


# ---------------------------------------------------------------------- text output
def render(mdp, res, ks: list[int] | None = None) -> str:
    """Human output: summary, values (a grid for grid models), policy arrows, v_k tables.

    Finite horizon adds the decision rule of every stage; the average-reward solvers print
    the gain with its certified bracket, and the bias in place of the values.
    """
    lines = [f"{mdp!r}", res.summary()]
    if not res.converged:
        lines.append("WARNING: not converged: the values below are NOT the asked accuracy")
    if res.extra.get("error_bound_note"):
        lines.append(f"NOTE: {res.extra['error_bound_note']}; certified instead: "
                     f"{res.extra.get('certified', 'only the sweep change')}")
    if mdp.terminal_values is not None:
        lines.append("utility convention: terminal states hold fixed values (shown in the tables); "
                     "reaching them is discounted")
    for k in ks or []:
        if res.history is not None and k < len(res.history):
            lines += [f"v_{k}:", value_table(mdp, res.history[k], digits=4)]
        else:
            lines.append(f"v_{k}: not reached (stopped after {res.iterations} sweeps)")
    if res.gain is not None:
        lo, hi = res.extra["gain_lower"], res.extra["gain_upper"]
        lines += [f"gain g = {res.gain:.10g} per step (certified: {lo:.10g} <= g* <= {hi:.10g}; "
                  f"exact gain of the policy below: {res.extra['gain_of_policy']:.10g})",
                  "bias h (relative values, weighted to 0 by the policy's stationary distribution):",
                  value_table(mdp, res.V), "policy:", policy_table(mdp, res)]
        return "\n".join(lines)
    if res.stage_values is not None:
        lines += ["values V_0 (all stages to go):", value_table(mdp, res.V), "policy of stage 0:", policy_table(mdp, res)]
        if len(res.stage_policies) <= 20:
            lines.append("decision rule by stage (one action per state, in state order):")
            lines += [f"  stage {t}: " + " ".join(mdp.action_labels[a] for a in rule)
                      for t, rule in enumerate(res.stage_policies)]
        return "\n".join(lines)
    lines += ["values:", value_table(mdp, res.V), "policy:", policy_table(mdp, res)]
    return "\n".join(lines)


def _plot(mdp, res, path: Path) -> None:
    from bellmanrl.viz.figure import new_figure, save_figure
    from bellmanrl.viz.grid import iteration_label, plot_residuals, plot_value_grid

    fig = new_figure(10, 4)
    ax1, ax2 = fig.subplots(1, 2)
    plot_value_grid(mdp, res.V, res.policy, ax=ax1, title=f"{mdp.name or 'model'}: {res.algo}")
    plot_residuals(res.residuals, ax=ax2, title="residual per iteration", threshold=res.threshold,
                   xlabel=iteration_label(res.algo))
    save_figure(fig, path)
