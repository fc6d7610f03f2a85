"""A writable place for Numba's compiled-kernel cache, chosen before Numba is imported.

Numba caches compiled kernels (``cache=True``) beside the source, in ``__pycache__``, or, when
that is read-only (a system-wide install), under the user's cache folder. With both read-only
(an unwritable install *and* HOME, as in some containers and CI sandboxes) it raises at import
time. :func:`ensure_writable_cache` points ``NUMBA_CACHE_DIR`` at a private temporary folder in
that case, so kernels still compile (and cache for the session) instead of a traceback.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["ensure_writable_cache"]


def _writable(folder: Path) -> bool:
    while not folder.exists():
        if folder.parent == folder:
            return False
        folder = folder.parent
    return folder.is_dir() and os.access(folder, os.W_OK | os.X_OK)


def ensure_writable_cache(package_dir: str | Path | None = None) -> str | None:
    """Set ``NUMBA_CACHE_DIR`` to a temporary folder when Numba could write its cache nowhere.

    Returns the folder it chose, or ``None`` when nothing needed changing (a user's own
    ``NUMBA_CACHE_DIR`` is always respected).
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    package_dir = Path(package_dir or Path(__file__).parent)
    home_cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    if _writable(package_dir) or _writable(home_cache):
        return None
    try:
        uid = os.getuid()
    except AttributeError:  # pragma: no cover - Windows
        uid = 0
    folder = Path(tempfile.gettempdir()) / f"bellmanrl-numba-{uid}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
    except OSError:
        folder = Path(tempfile.mkdtemp(prefix="bellmanrl-numba-"))
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    return str(folder)
