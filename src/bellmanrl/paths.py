"""Checks on the files and folders a user names for output, done before any work starts.

An output that cannot be written should be refused in the first second, not after an hour of
training: :func:`check_output_file` (a file such as ``--plot out.png``) and
:func:`check_output_dir` (a run folder such as ``--run-dir``) raise
:class:`~bellmanrl.errors.ConfigError` naming the flag and the reason.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from bellmanrl.errors import ConfigError

__all__ = ["IMAGE_SUFFIXES", "check_output_dir", "check_output_file", "image_suffixes"]

#: Suffixes an episode recording may have.
VIDEO_SUFFIXES = (".gif", ".mp4")


def image_suffixes() -> tuple[str, ...]:
    """Suffixes Matplotlib's Agg canvas can write (``.png``, ``.pdf``, ``.svg``, ...)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    return tuple(sorted("." + k for k in FigureCanvasAgg(Figure()).get_supported_filetypes()))


IMAGE_SUFFIXES = ("image",)  # marker: resolved lazily by image_suffixes() (importing Matplotlib is slow)


def _writable_parent(path: Path) -> Path | None:
    """The nearest existing ancestor of ``path``, if it is a folder we may create entries in."""
    parent = path.parent if str(path.parent) else Path(".")
    while not parent.exists():
        if parent.parent == parent:
            return None
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        return None
    return parent


def check_output_file(path: str | Path, flag: str, suffixes: Iterable[str] | None = None) -> Path:
    """``path`` as a :class:`Path` if it can be written as a new or replaced file of an allowed suffix.

    ``suffixes``: allowed suffixes (``IMAGE_SUFFIXES`` for what Matplotlib writes), or ``None``
    for any. Raises :class:`ConfigError` for a folder, an unknown suffix or an unwritable place.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a folder; give a file name")
    if suffixes is not None:
        allowed = tuple(suffixes)
        if allowed == IMAGE_SUFFIXES:
            allowed = image_suffixes()
        if path.suffix.lower() not in allowed:
            names = ", ".join(allowed[:-1]) + " or " + allowed[-1] if len(allowed) > 1 else allowed[0]
            raise ConfigError(f"{flag} must end in {names}, got {path.name!r}")
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(f"{flag} {path}: the file exists and is not writable")
    parent = _writable_parent(path)
    if parent is None:
        raise ConfigError(f"{flag} {path}: cannot write there (no writable folder)")
    return path


def check_output_dir(path: str | Path, flag: str) -> Path:
    """``path`` as a :class:`Path` if it is (or can become) a folder; :class:`ConfigError` otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{flag} {path}: exists and is a file, not a folder")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise ConfigError(f"{flag} {path}: {parent} is a file, not a folder")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise ConfigError(f"{flag} {path}: the folder is not writable")
    elif _writable_parent(path / "x") is None:
        raise ConfigError(f"{flag} {path}: cannot create the folder there")
    return path
