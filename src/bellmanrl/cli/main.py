"""Entry point of the ``bellmanrl`` command.

Each command is a module of :mod:`bellmanrl.cli` that defines ``register(subparsers)``;
``register`` adds its sub-parser and sets ``func`` to a handler ``func(args) -> int``.
Modules are found by name, so adding a command means adding one file.

Every :class:`~bellmanrl.errors.BellmanRLError` (and a missing or unreadable file) becomes
one line ``bellmanrl: error: ...`` on stderr and exit status 2: users never see a traceback
for their own mistakes. ``BELLMANRL_DEBUG=1`` re-raises for developers.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from bellmanrl import __version__
from bellmanrl.errors import BellmanRLError

EXIT_USER_ERROR = 2


class _Parser(argparse.ArgumentParser):
    """argparse with our one-line error format (argparse already exits with status 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USER_ERROR, f"bellmanrl: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every command module's sub-parser."""
    parser = _Parser(prog="bellmanrl", description="Reinforcement learning from the Bellman equation to deep RL.")
    parser.add_argument("--version", action="version", version=f"bellmanrl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    import bellmanrl.cli as pkg

    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
        if info.name in {"main", "common"} or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"bellmanrl.cli.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USER_ERROR
    try:
        return int(args.func(args) or 0)
    except BellmanRLError as exc:
        if os.environ.get("BELLMANRL_DEBUG"):
            raise
        print(f"bellmanrl: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        if os.environ.get("BELLMANRL_DEBUG"):
            raise
        name = getattr(exc, "filename", None) or ""
        print(f"bellmanrl: error: {exc.strerror or exc}: {name}".rstrip(": "), file=sys.stderr)
        return EXIT_USER_ERROR
    except BrokenPipeError:
        # Output piped into e.g. `head` that closed early: not an error of ours or the user's.
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except KeyboardInterrupt:
        print("bellmanrl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
