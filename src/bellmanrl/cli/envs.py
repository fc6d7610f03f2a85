"""``bellmanrl envs``: every environment, parallel environment and chain preset, one line each."""

from __future__ import annotations

import argparse

from bellmanrl.cli.common import print_json


def register(subparsers) -> None:
    """Add the ``envs`` command."""
    p = subparsers.add_parser("envs", help="list environments and Markov-chain presets",
                              description="List every registered environment and Markov-chain preset.")
    p.add_argument("--json", action="store_true", help="print one JSON object: {envs: [{id, description}]}")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the list."""
    from bellmanrl.envs import list_envs

    rows = list_envs()
    if args.json:
        print_json({"envs": [{"id": i, "description": d} for i, d in rows]})
        return 0
    width = max(len(i) for i, _ in rows)
    for env_id, desc in rows:
        print(f"{env_id:<{width}}  {desc}")
    return 0
