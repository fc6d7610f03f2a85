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
from bellmanrl.errors import BellmanRLError, ConfigError

EXIT_USER_ERROR = 2
#: Every command's ``--seed`` lies in 0..MAX_SEED: NumPy refuses negative seeds, torch seeds
#: above 2**64, and seeds are offset per run (SEED + k), so one range holds for all of them.
MAX_SEED = 2**32 - 1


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
        _check_common(args)
        return int(args.func(args) or 0)
    except BellmanRLError as exc:
        if os.environ.get("BELLMANRL_DEBUG"):
            raise
        print(f"bellmanrl: error: {one_line(str(exc))}", file=sys.stderr)
        return EXIT_USER_ERROR
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        if os.environ.get("BELLMANRL_DEBUG"):
            raise
        name = getattr(exc, "filename", None) or ""
        print(f"bellmanrl: error: {exc.strerror or exc}: {name}".rstrip(": "), file=sys.stderr)
        return EXIT_USER_ERROR
    except MemoryError:
        # Sizes are estimated before allocating; this is the backstop for one that was not.
        if os.environ.get("BELLMANRL_DEBUG"):
            raise
        print("bellmanrl: error: out of memory: the request is larger than this machine can hold", file=sys.stderr)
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


def one_line(message: str) -> str:
    """A message on one line: a library's multi-line text (a PyTorch size mismatch) joined with '; '."""
    parts = [" ".join(ln.split()) for ln in message.splitlines()]
    return "; ".join(p for p in parts if p) or "(no detail)"


def _check_common(args: argparse.Namespace) -> None:
    """Checks shared by every command: a ``--seed`` in 0..MAX_SEED."""
    seed = getattr(args, "seed", None)
    if seed is not None and not (isinstance(seed, int) and 0 <= seed <= MAX_SEED):
        raise ConfigError(f"--seed must be an integer in 0..{MAX_SEED}, got {seed}")


if __name__ == "__main__":
    sys.exit(main())
