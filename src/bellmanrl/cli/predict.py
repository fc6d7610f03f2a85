"""``bellmanrl predict``: V per state from recorded episodes (first-visit MC, every-visit MC, TD(0))."""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser(
        "predict",
        help="estimate V per state from an episodes file (mc-first-visit, mc-every-visit, td0)",
        description="Estimate state values from recorded episodes. The file is JSON: a list of episodes, each a "
        "list of steps [state, reward] or [state, action, reward], the reward received on leaving the state.",
    )
    p.add_argument("algo", choices=["mc-first-visit", "mc-every-visit", "td0"])
    p.add_argument("--episodes-file", type=Path, required=True, metavar="F", help="JSON file of recorded episodes")
    p.add_argument("--gamma", type=float, default=1.0, help="discount (default 1)")
    p.add_argument("--alpha", type=float, default=None,
                   help="step size in (0, 1]; Monte Carlo without it averages returns, TD(0) defaults to 0.1")
    p.add_argument("--sweeps", type=int, default=1, help="passes over the episodes (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object with V keyed by state")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from bellmanrl.cli.common import print_json
    from bellmanrl.tabular.offline import load_episodes, predict_offline

    episodes = load_episodes(args.episodes_file)
    res = predict_offline(episodes, args.algo, gamma=args.gamma, alpha=args.alpha, sweeps=args.sweeps)
    if args.json:
        print_json(res.to_dict())
        return 0
    how = f"alpha {res.alpha:g}" if res.alpha is not None else "sample average"
    print(f"{res.algo} over {res.episodes} episodes ({res.steps} steps), gamma {res.gamma:g}, {how}")
    width = max(5, *(len(str(s)) for s in res.V))
    print(f"{'state':>{width}}  {'V':>9}  visits")
    for s, v in res.V.items():
        print(f"{str(s):>{width}}  {v:9.4f}  {res.visits[s]}")
    return 0
