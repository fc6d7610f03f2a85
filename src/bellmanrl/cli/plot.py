"""``bellmanrl plot RUN_DIR ... [--out F.png]``: learning curves, runs overlaid, seeds with intervals."""

from __future__ import annotations

from pathlib import Path

from bellmanrl.errors import ConfigError


def register(subparsers) -> None:
    p = subparsers.add_parser("plot", help="plot learning curves of one or more runs",
                              description="Plot episode return against environment steps. Runs with the same "
                                          "algorithm and environment (e.g. several seeds) are averaged with a "
                                          "shaded 95%% interval; --label overrides the grouping.")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", metavar="FILE", help="image file (default RUN_DIR/learning_curve.png of the first run)")
    p.add_argument("--window", type=int, default=20, help="episodes in the trailing mean (default 20)")
    p.add_argument("--label", action="append", metavar="LABEL",
                   help="label per run, in order (repeat; runs with equal labels are averaged)")
    p.add_argument("--title", default="Learning curves")
    p.set_defaults(func=run)


def run(args) -> int:
    from bellmanrl.deep.evaluation import plot_learning_curves, run_label
    from bellmanrl.deep.run import read_episodes

    if args.label and len(args.label) != len(args.run_dirs):
        raise ConfigError(f"--label given {len(args.label)} times for {len(args.run_dirs)} runs")
    if args.window < 1:
        raise ConfigError(f"--window must be >= 1, got {args.window}")
    curves = []
    for i, d in enumerate(args.run_dirs):
        ep = read_episodes(d)
        label = args.label[i] if args.label else run_label(Path(d))
        curves.append((label, ep["step"], ep["return"]))
    out = Path(args.out) if args.out else Path(args.run_dirs[0]) / "learning_curve.png"
    plot_learning_curves(curves, out, window=args.window, title=args.title)
    print(f"wrote {out} ({len(curves)} run{'s' if len(curves) != 1 else ''})")
    return 0
