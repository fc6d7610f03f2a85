"""``bellmanrl solve ENV``: plan on an exact model by value, policy or modified policy iteration, or evaluate a policy.

Exit status: 0 when the solver converged, 1 when it stopped without reaching the asked
accuracy (the result is still printed, marked NOT converged), 2 for a user error (one line).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bellmanrl.cli.common import add_env_options

ALGOS = ("value-iteration", "policy-iteration", "modified-policy-iteration", "evaluate")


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
               "  bellmanrl solve bellmanrl/FrozenLake-v0 --gamma 1 --algo evaluate --policy 'LUUU L.L. UDL. .RD.'\n"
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
    p.add_argument("--show-k", metavar="K,...", help="also print v_k for these k (evaluate and value-iteration), e.g. 1,2,3")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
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


def solve(args, mdp):
    """Run the chosen solver on ``mdp``; return the SolverResult."""
    from bellmanrl.errors import ConfigError
    from bellmanrl.planning import evaluate_policy, modified_policy_iteration, policy_iteration, value_iteration

    history = bool(_ks(args.show_k))
    kw = {} if args.max_iter is None else {"max_iter": args.max_iter}
    if args.algo == "evaluate":
        policy = resolve_policy(args.policy or "random", mdp)
        return evaluate_policy(mdp, policy, theta=1e-8 if args.theta is None else args.theta,
                               method=args.method or "synchronous", return_history=history, **kw)
    eps = 1e-6 if args.theta is None else args.theta
    if args.algo == "value-iteration":
        if args.policy:
            raise ConfigError("--policy is used by --algo evaluate and policy-iteration, not value-iteration")
        return value_iteration(mdp, epsilon=eps, method=args.method or "jacobi", return_history=history, **kw)
    if history:
        raise ConfigError("--show-k needs --algo evaluate or value-iteration (the v_k sequence)")
    if args.algo == "policy-iteration":
        start = None
        if args.policy:
            start = resolve_policy(args.policy, mdp)
            if start.ndim != 1:
                raise ConfigError("policy iteration starts from a deterministic policy (one action per state)")
        return policy_iteration(mdp, policy0=start, epsilon=eps, evaluation=args.method or "auto", **kw)
    if args.policy:
        raise ConfigError("--policy is used by --algo evaluate and policy-iteration, not modified-policy-iteration")
    if args.method:
        raise ConfigError("--method does not apply to modified-policy-iteration")
    return modified_policy_iteration(mdp, m=args.m, epsilon=eps, **kw)


def run(args) -> int:
    from bellmanrl.cli.common import print_json

    mdp = load_mdp(args.env, args.env_kwarg, args.gamma, args.gym_packages)
    ks = _ks(args.show_k)
    res = solve(args, mdp)
    if args.plot is not None:
        _plot(mdp, res, args.plot)
    if args.json:
        out = res.to_dict()
        out.update(env=args.env, n_states=mdp.n_states, n_actions=mdp.n_actions,
                   state_labels=list(mdp.state_labels), action_labels=list(mdp.action_labels))
        if ks:
            out["v_k"] = {str(k): res.history[k] for k in ks if k < len(res.history)}
        if args.plot is not None:
            out["plot"] = str(args.plot)
        print_json(out)
    else:
        print(render(mdp, res, ks))
        if args.plot is not None:
            print(f"figure: {args.plot}")
    return 0 if res.converged else 1


# ---------------------------------------------------------------------- text output
def render(mdp, res, ks: list[int] | None = None) -> str:
    """Human output: summary, values (a grid for grid models), policy arrows, v_k tables."""
    lines = [f"{mdp!r}", res.summary()]
    if not res.converged:
        lines.append("WARNING: not converged: the values below are NOT the asked accuracy")
    for k in ks or []:
        if res.history is not None and k < len(res.history):
            lines += [f"v_{k}:", value_table(mdp, res.history[k])]
        else:
            lines.append(f"v_{k}: not reached (stopped after {res.iterations} sweeps)")
    lines += ["values:", value_table(mdp, res.V), "policy:", policy_table(mdp, res)]
    return "\n".join(lines)


def value_table(mdp, V: np.ndarray) -> str:
    """Values on the grid (solid cells ``#``), or one ``state  value`` line per state."""
    lay = mdp.layout
    if lay is None:
        w = max(len(s) for s in mdp.state_labels)
        return "\n".join(f"  {lab:<{w}}  {v: .4f}" for lab, v in zip(mdp.state_labels, V))
    grid = lay.to_grid(V)
    cells = [["#" if np.isnan(x) else f"{x:.3f}" for x in row] for row in grid]
    w = max(len(c) for row in cells for c in row)
    return "\n".join("  " + " ".join(c.rjust(w) for c in row) for row in cells)


def policy_table(mdp, res) -> str:
    """Arrows on the grid (terminal cells show their map letter or ``.``), or ``state  action`` lines."""
    from bellmanrl.mdp import format_policy

    pol = np.asarray(res.policy, dtype=np.int64)
    note = ""
    if res.evaluated_policy is not None and not np.all(np.isin(res.evaluated_policy, (0.0, 1.0))):
        note = "  (stochastic policy evaluated; arrows show the greedy policy of its Q)"
    lay = mdp.layout
    if lay is None:
        w = max(len(s) for s in mdp.state_labels)
        body = "\n".join(f"  {lab:<{w}}  {mdp.action_labels[a]}" + (" (terminal)" if t else "")
                         for lab, a, t in zip(mdp.state_labels, pol, mdp.terminal))
        return body + ("\n" + note if note else "")
    glyphs = format_policy(pol, mdp.action_labels)
    rows = [["#"] * lay.cols for _ in range(lay.rows)]
    for s, (r, c) in enumerate(lay.cell_of_state):
        if mdp.terminal[s]:
            ch = lay.cells[r][c]
            rows[r][c] = ch if ch not in ".FS" else "."
        else:
            rows[r][c] = glyphs[s]
    return "\n".join("  " + " ".join(row) for row in rows) + ("\n" + note if note else "")


def _plot(mdp, res, path: Path) -> None:
    from matplotlib.figure import Figure

    from bellmanrl.viz.grid import plot_residuals, plot_value_grid, save_figure

    fig = Figure(figsize=(10, 4), constrained_layout=True)
    ax1, ax2 = fig.subplots(1, 2)
    plot_value_grid(mdp, res.V, res.policy, ax=ax1, title=f"{mdp.name or 'model'}: {res.algo}")
    plot_residuals(res.residuals, ax=ax2, title="residual per iteration", threshold=res.threshold)
    save_figure(fig, path)
