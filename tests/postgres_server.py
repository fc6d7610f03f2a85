"""A throwaway PostgreSQL server for the tests (imported by them, collected by none).

``pgserver`` (a PyPI package shipping PostgreSQL's binaries, in the ``[test]`` extra) starts one
in a folder of the test's own, so the PostgreSQL tests run wherever the test extra is installed.
Without it, a system installation's ``initdb`` + ``pg_ctl`` start one on a loopback port (run as
an unprivileged user when the tests run as root, since PostgreSQL refuses root). With neither,
the tests that need a server are skipped, saying so.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
from contextlib import contextmanager
from pathlib import Path

try:
    import pgserver
except ImportError:  # the [test] extra is not installed
    pgserver = None

INITDB = shutil.which("initdb") or next(iter(sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"))), None)
AVAILABLE = pgserver is not None or INITDB is not None
MISSING = "neither the pgserver package (bellmanrl[test]) nor PostgreSQL's initdb is installed on this machine"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def postgres_server(root: Path, base: Path):
    """Yield the URL of a fresh PostgreSQL server whose files live under ``root``.

    ``base`` is the tests' temporary folder (made reachable for the unprivileged user).
    """
    if os.geteuid() == 0:  # PostgreSQL refuses root; its unprivileged user must reach the folder
        os.chmod(root, 0o777)
        for parent in root.parents:
            if str(parent).startswith(str(base)):
                os.chmod(parent, os.stat(parent).st_mode | 0o711)
    if pgserver is not None:  # as root it runs the server as its own user, "pgserver"
        server = pgserver.get_server(root / "pgdata", cleanup_mode="stop")
        try:
            yield server.get_uri()
        finally:
            server.cleanup()
        return
    bindir = Path(INITDB).parent
    data = root / "data"
    as_user = ["runuser", "-u", "nobody", "--"] if os.geteuid() == 0 else []
    subprocess.run([*as_user, str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "postgres"],
                   check=True, capture_output=True, timeout=120)
    port = _free_port()
    subprocess.run([*as_user, str(bindir / "pg_ctl"), "-D", str(data), "-w", "-l", str(root / "log"),
                    "-o", f"-p {port} -k {root} -c listen_addresses=127.0.0.1", "start"],
                   check=True, capture_output=True, timeout=120)
    try:
        yield f"postgresql://postgres@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run([*as_user, str(bindir / "pg_ctl"), "-D", str(data), "-m", "fast", "stop"],
                       capture_output=True, timeout=120)
