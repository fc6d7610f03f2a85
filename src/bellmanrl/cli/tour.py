"""``bellmanrl tour``: the guided run (the README's main job)."""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("tour", help="a guided run through the toolkit, writing figures and a summary")
    p.add_argument("--run-dir", type=Path, default=None, help="folder for figures and summary (default runs/tour-DATE)")
    p.add_argument("--seed", type=int, default=0, help="seed for every random draw of the tour")
    p.add_argument("--quick", action="store_true", help="smallest budgets (used by the tests)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from bellmanrl.tour import run_tour

    run_tour(args.run_dir, seed=args.seed, quick=args.quick)
    return 0
