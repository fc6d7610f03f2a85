"""Run folders: one fresh, timestamped folder per run, so no run overwrites another.

Every command that writes results (``train``, ``tune``, ``compare``, ``tour``) names its
default folder ``runs/<part>-<part>-...-YYYYmmdd-HHMMSS``, with ``-1``, ``-2``, ... appended
when two runs start in the same second.
"""

from __future__ import annotations

import datetime as _dt
import re
from pathlib import Path


def slug(text: str) -> str:
    """A file-name-safe version of an algorithm or environment name (``/`` and the like become ``_``)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(text)).strip("_") or "run"


def new_run_dir(*parts: str, root: str | Path = "runs", create: bool = True) -> Path:
    """A fresh ``root/<parts>-YYYYmmdd-HHMMSS`` folder, suffixed ``-1``, ``-2``, ... when it exists.

    Parameters
    ----------
    *parts : str
        Name parts (kind, algorithm, environment, seed), each made file-name safe by :func:`slug`.
    root : str or Path
        Parent folder.
    create : bool
        Create the folder (with its parents). A caller that creates it itself (a run that
        writes its config first) passes False and gets a name no folder has yet.
    """
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path(root) / "-".join([*(slug(p) for p in parts), stamp])
    path, k = base, 1
    while path.exists():
        path, k = Path(f"{base}-{k}"), k + 1
    if create:
        path.mkdir(parents=True)
    return path
