"""Files replaced atomically: a reader (or the next run after a kill) sees the old file or the new one.

A file is written to a temporary sibling ``.NAME.tmp-PID``, flushed to disk (``fsync``) and
renamed over the old one (``os.replace``, atomic on POSIX and Windows). A process killed
before the rename leaves the old file whole and a temporary, which the next writer in the
folder removes (:func:`clean_stale_temporaries`). Run folders, checkpoints and saved agents
all write this way.
"""

from __future__ import annotations

import os
from pathlib import Path


def clean_stale_temporaries(folder: Path) -> list[Path]:
    """Remove ``.NAME.tmp-PID`` files of :func:`atomic_write_bytes` whose writer is gone; return them.

    A process killed between writing its temporary file and the rename leaves one behind; the
    next start in the same folder deletes it. A live process's temporary file is left alone.
    """
    removed = []
    for tmp in Path(folder).glob(".*.tmp-*"):
        pid = tmp.name.rsplit("-", 1)[-1]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
            alive = int(pid) != os.getpid()  # our own leftover (an earlier call in this process) is stale
        except ProcessLookupError:
            alive = False
        except (PermissionError, OverflowError):
            alive = True
        if not alive:
            try:
                tmp.unlink()
                removed.append(tmp)
            except OSError:
                # Best effort: another start may have removed it first, or the folder is
                # read-only; a leftover temporary file harms nothing, so startup goes on.
                pass
    return removed


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the new one, never half."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
