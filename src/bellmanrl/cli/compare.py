"""``bellmanrl compare``: algorithms x seeds, a table with 95% intervals and learning curves."""

from __future__ import annotations

import sys
from pathlib import Path

from bellmanrl.errors import ConfigError
from bellmanrl.cli.tune import (
    add_backend_arguments,
    add_study_parser,
    backend_of,
    objective_spec,
    print_result,
    progress_reporter,
)


def register(sub) -> None:
    p = add_study_parser(
        sub,
        "compare",
        help="compare algorithms over seeds: 95%% intervals and learning curves (local or Ray)",
        description="Run every algorithm of ALGOS for K seeds on ENV and report the mean with a 95%% interval "
        "(t-based by default, --ci bootstrap for the percentile bootstrap) and overlaid learning curves.",
        target=("algos", "ALGO[,ALGO...]", "comma-separated algorithms or labels of --params tables"),
        default_seeds=5,
    )
    p.add_argument("--params", type=Path, default=None, metavar="FILE.toml",
                   help="parameters per label: [label] tables, with algo = NAME to reuse an algorithm")
    p.add_argument("--ci", choices=["t", "bootstrap"], default="t", help="interval over seeds (default t-based)")
    add_backend_arguments(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from bellmanrl.experiments.compare import compare, read_entries

    labels = [a.strip() for a in args.algos.split(",") if a.strip()]
    entries = read_entries(labels, args.params)
    spec = objective_spec(args, entries[0].algo)
    with progress_reporter(args, f"compare {args.algos} {args.env}", len(entries) * spec.seeds, "seed") as prog:
        result = compare(
            entries,
            spec,
            ci=args.ci,
            backend=backend_of(args),
            run_dir=args.run_dir,
            echo=None if prog.quiet else prog.note,
            command=["bellmanrl", *sys.argv[1:]],
            progress=prog,
        )
    print_result(args, result)
    if result.rows and all(row["seeds"] == 0 for row in result.rows):
        first = next((row["errors"][0] for row in result.rows if row.get("errors")), "no message")
        raise ConfigError(f"every seed of every algorithm failed (first: {first})")
    return 0
