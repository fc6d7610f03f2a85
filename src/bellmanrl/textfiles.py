"""Reading the text files users hand us (models, chains, policies, episodes, configs), safely.

A file that is not what it claims (binary, Latin-1, UTF-16, nested ten thousand levels deep,
a 5000-digit number) must give one clear error naming the file, not a ``UnicodeDecodeError``,
a ``RecursionError`` or a ``ValueError`` from deep inside a parser. Every reader of a user's
JSON or TOML goes through :func:`read_text`, :func:`parse_json` and :func:`parse_toml`.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from bellmanrl.errors import BellmanRLError, ModelFileError

__all__ = ["check_text_head", "parse_json", "parse_toml", "read_text"]


def read_text(path: str | Path, error: type[BellmanRLError] = ModelFileError) -> str:
    """The UTF-8 text of ``path``; ``error`` (naming the file) when it is missing, a folder or not UTF-8 text."""
    path = Path(path)
    if path.is_dir():
        raise error(f"{path}: is a folder, not a file")
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    check_text_head(raw[:8192], path, error)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}: {raw[exc.start:exc.start + 1]!r}); "
                    "save it as UTF-8") from None
    return text.removeprefix("\ufeff")


def check_text_head(head: bytes, path: str | Path, error: type[BellmanRLError] = ModelFileError) -> None:
    """Refuse a file whose first bytes ``head`` show it is binary (a NUL byte outside a UTF-16 BOM file)."""
    if b"\x00" in head[:8192] and not head.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise error(f"{path}: a binary file, not UTF-8 text")


def parse_json(text: str, path: str | Path, error: type[BellmanRLError] = ModelFileError) -> Any:
    """``json.loads`` with every parser failure (syntax, nesting depth, huge integers) as ``error``."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not valid JSON: line {exc.lineno} column {exc.colno}: {exc.msg}") from None
    except RecursionError:
        raise error(f"{path}: JSON nested too deeply to read") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise error(f"{path}: not valid JSON: {str(exc).split(';')[0]}") from None


def parse_toml(text: str, path: str | Path, error: type[BellmanRLError] = ModelFileError) -> dict[str, Any]:
    """``tomllib.loads`` with every parser failure (syntax, nesting depth, huge integers) as ``error``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise error(f"{path}: TOML nested too deeply to read") from None
    except ValueError as exc:
        raise error(f"{path}: not valid TOML: {str(exc).split(';')[0]}") from None
