"""Small helpers shared by command modules: ``--env-kwarg`` parsing and JSON output."""

from __future__ import annotations

import json
import sys
from typing import Any

from bellmanrl.errors import ConfigError
from bellmanrl.jsonable import to_jsonable

__all__ = ["parse_kwargs", "parse_value", "print_json", "to_jsonable"]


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


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout."""
    json.dump(to_jsonable(obj), sys.stdout)
    sys.stdout.write("\n")
