"""``bellmanrl bandit ALGO[,ALGO...]``: the k-armed testbed (Sutton & Barto chapter 2) on the compiled path."""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser(
        "bandit",
        help="k-armed bandit testbed: greedy, epsilon-greedy, optimistic, ucb, gradient, thompson",
        description="Run bandit algorithms on the k-armed testbed, every algorithm on the same testbeds, and "
        "report the average reward and the fraction of optimal pulls per step (Sutton & Barto Fig. 2.2-2.5). "
        "Each ALGO is NAME[:KEY=VALUE...] with keys epsilon, alpha (a number, or 'average'), q_init, c, "
        "baseline, label; e.g. greedy,epsilon-greedy:epsilon=0.01,epsilon-greedy:epsilon=0.1",
    )
    p.add_argument("algos", metavar="ALGO[,ALGO...]", help="comma-separated bandit algorithms")
    p.add_argument("--arms", type=int, default=10, help="number of arms k (default 10)")
    p.add_argument("--runs", type=int, default=2000, help="independent runs (default 2000)")
    p.add_argument("--steps", type=int, default=1000, help="pulls per run (default 1000)")
    p.add_argument("--rewards", default="gaussian", choices=["gaussian", "bernoulli"], help="reward distribution")
    p.add_argument("--mean", type=float, default=0.0, help="mean of the true values q* (Gaussian; Fig. 2.5 uses 4)")
    p.add_argument("--nonstationary", action="store_true",
                   help="q* start equal and random-walk by N(0, walk-std^2) after every pull (Exercise 2.5)")
    p.add_argument("--walk-std", type=float, default=0.01, help="random-walk step of a non-stationary testbed")
    p.add_argument("--seed", type=int, default=0, help="seed of the testbeds and the agents")
    p.add_argument("--json", action="store_true", help="print one JSON object with both curves of every algorithm")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png", help="save average reward and %% optimal action against steps")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from bellmanrl.cli.common import print_json
    from bellmanrl.tabular.bandits import BanditTestbed, compare_bandits, parse_agent

    agents = [parse_agent(a) for a in args.algos.split(",") if a.strip()]
    testbed = BanditTestbed(arms=args.arms, rewards=args.rewards, mean=args.mean, nonstationary=args.nonstationary,
                      walk_std=args.walk_std)
    results = compare_bandits(agents, testbed, runs=args.runs, steps=args.steps, seed=args.seed)
    if args.plot is not None:
        _plot(results, args.plot)
    if args.json:
        out = {"testbed": testbed.__dict__, "runs": args.runs, "steps": args.steps, "seed": args.seed,
               "results": [r.to_dict() for r in results]}
        if args.plot is not None:
            out["plot"] = str(args.plot)
        print_json(out)
        return 0
    print(f"{args.arms}-armed {args.rewards} testbed{' (non-stationary)' if args.nonstationary else ''}, "
          f"{args.runs} runs x {args.steps} steps, seed {args.seed}")
    for r in results:
        print("  " + r.summary())
    if args.plot is not None:
        print(f"figure: {args.plot}")
    return 0


def _plot(results, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 6), layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True)
    for r in results:
        steps = range(1, r.steps + 1)
        top.plot(steps, r.average_reward, lw=1.0, label=r.agent.label)
        bottom.plot(steps, 100 * r.optimal_fraction, lw=1.0, label=r.agent.label)
    top.set_ylabel("average reward")
    bottom.set_ylabel("% optimal action")
    bottom.set_xlabel("steps")
    top.legend(fontsize=8, loc="lower right")
    top.set_title(f"{results[0].runs} runs, {results[0].testbed.arms} arms", fontsize=9)
    fig.savefig(path, dpi=120)
