"""Small helpers shared by command modules: ``--env-kwarg`` parsing and JSON output."""

from __future__ import annotations

import json
import sys
from typing import Any

from bellmanrl.errors import ConfigError
from bellmanrl.jsonable import to_jsonable

__all__ = ["add_env_options", "parse_env_kwargs", "parse_kwargs", "parse_value", "print_json", "to_jsonable", "typed_env_kwargs"]


def parse_value(text: str) -> Any:
    """Read a command-line value as JSON when it parses (numbers, booleans, lists), else a string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        low = text.lower()
        if low in {"true", "false"}:
            return low == "true"
        return text


def parse_kwargs(pairs: list[str] | None, flag: str = "--env-kwarg") -> dict[str, Any]:
    """Turn ``["k=v", ...]`` into a dict; values are read by :func:`parse_value`."""
    out: dict[str, Any] = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise ConfigError(f"{flag} expects key=value, got {pair!r}")
        key, value = pair.split("=", 1)
        if not key:
            raise ConfigError(f"{flag} expects key=value, got {pair!r}")
        out[key.strip().replace("-", "_")] = parse_value(value)
    return out


def parse_env_kwargs(pairs: list[str] | None, flag: str = "--env-kwarg") -> dict[str, Any]:
    """``["k=v", ...]`` as a dict of :class:`~bellmanrl.envs.CliValue` strings: the one door
    (:func:`bellmanrl.envs.make`) types each from the environment's signature."""
    from bellmanrl.envs import CliValue

    out: dict[str, Any] = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise ConfigError(f"{flag} expects key=value, got {pair!r}")
        key, value = pair.split("=", 1)
        key = key.strip().replace("-", "_")
        if not key.isidentifier():
            raise ConfigError(f"{flag} expects key=value with a keyword name as key, got {pair!r}")
        out[key] = CliValue(value)
    return out


def add_env_options(parser, kwarg: bool = True) -> None:
    """``--env-kwarg K=V`` (repeatable) and ``--gym-packages MOD [MOD ...]`` on a command that takes an env."""
    if kwarg:
        parser.add_argument("--env-kwarg", action="append", default=[], metavar="K=V",
                            help="environment argument, typed from the environment's signature (repeatable)")
    parser.add_argument("--gym-packages", nargs="+", default=[], metavar="MOD",
                        help="import these modules first (they register environments), as rl-baselines3-zoo's flag")


def typed_env_kwargs(env_id: str, pairs: list[str] | None, gym_packages=()) -> dict[str, Any]:
    """``--env-kwarg`` pairs converted to the types ``env_id``'s constructor asks for (for configs
    that store them), checked against its signature."""
    from bellmanrl.envs.resolve import typed_kwargs

    return typed_kwargs(env_id, parse_env_kwargs(pairs), gym_packages)


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout."""
    json.dump(to_jsonable(obj), sys.stdout)
    sys.stdout.write("\n")
