"""``bellmanrl plot RUN_DIR ... [--out F.png]``: learning curves, runs overlaid, seeds with intervals."""

from __future__ import annotations

import sys
from pathlib import Path

from bellmanrl.errors import ConfigError


def register(subparsers) -> None:
    p = subparsers.add_parser("plot", help="plot learning curves of one or more runs",
                              description="Plot episode return against environment steps. Runs with the same "
                                          "algorithm and environment (e.g. several seeds) are averaged with a "
                                          "shaded 95%% interval; --label overrides the grouping. Runs that share "
                                          "a seed are never averaged (one seed would count twice).")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", metavar="FILE", help="image file (default RUN_DIR/learning_curve.png of the first run)")
    p.add_argument("--window", type=int, default=20, help="episodes in the trailing mean (default 20)")
    p.add_argument("--label", action="append", metavar="LABEL",
                   help="label per run, in order (repeat; runs with equal labels are averaged)")
    p.add_argument("--title", default=None, help="figure title (default: the runs' algorithms and environments)")
    p.set_defaults(func=run)


def run(args) -> int:
    from bellmanrl.deep.evaluation import BEST_RETURN, plot_learning_curves, run_info
    from bellmanrl.deep.run import read_episodes, read_resumes

    if args.label and len(args.label) != len(args.run_dirs):
        raise ConfigError(f"--label given {len(args.label)} times for {len(args.run_dirs)} runs")
    if args.window < 1:
        raise ConfigError(f"--window must be >= 1, got {args.window}")
    from bellmanrl.paths import IMAGE_SUFFIXES, check_output_file

    from bellmanrl.deep.seeds import is_parent, seed_dirs

    if any(is_parent(d) for d in args.run_dirs):  # a folder of seeds: its seed-S/ runs, averaged with a band
        if args.label:
            raise ConfigError("--label applies to single runs; a folder of seeds is labelled by its algorithm")
        default_out = Path(args.run_dirs[0]) / "learning_curve.png"
        args.run_dirs = [str(s) for d in args.run_dirs for s in (seed_dirs(d) if is_parent(d) else [d])]
        args.out = args.out or str(default_out)
    check_output_file(args.out or Path(args.run_dirs[0]) / "learning_curve.png", "--out", IMAGE_SUFFIXES)
    curves, infos, seen = [], [], {}
    by_label: dict[str, dict[int, str]] = {}
    for i, d in enumerate(args.run_dirs):
        key = Path(d).resolve()
        if key in seen:
            print(f"bellmanrl plot: {d} is given twice; plotted once", file=sys.stderr)
            continue
        seen[key] = d
        ep = read_episodes(d)
        info = run_info(d)
        label = args.label[i] if args.label else info["label"]
        seed = info["seed"]
        if seed is not None:
            other = by_label.setdefault(label, {}).get(seed)
            if other is not None:
                raise ConfigError(f"runs {other} and {d} both have seed {seed}: averaging them would count one "
                                  f"seed twice; give them different --label values")
            by_label[label][seed] = d
        infos.append(info)
        curves.append((label, ep["step"], ep["return"], read_resumes(d)))
    algos = list(dict.fromkeys(i["algo"] for i in infos if i["algo"]))
    envs = list(dict.fromkeys(i["env_id"] for i in infos if i["env_id"]))
    title = args.title or (f"{', '.join(algos) or 'runs'} on {', '.join(envs)}" if envs else "Learning curves")
    optimum = BEST_RETURN.get(envs[0]) if len(envs) == 1 else None
    out = Path(args.out) if args.out else Path(args.run_dirs[0]) / "learning_curve.png"
    plot_learning_curves(curves, out, window=args.window, title=title, optimum=optimum)
    print(f"wrote {out} ({len(curves)} run{'s' if len(curves) != 1 else ''})")
    return 0
