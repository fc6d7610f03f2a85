"""A study on a real PostgreSQL server continues across calls, as one on SQLite does.

The test starts a throwaway PostgreSQL cluster on a loopback port (``initdb`` + ``pg_ctl``,
run as an unprivileged user when the tests run as root, since PostgreSQL refuses root) and
removes it afterwards.
"""

import os
import shutil
import socket
import subprocess
from pathlib import Path

import pytest

from bellmanrl.experiments.objectives import ObjectiveSpec
from bellmanrl.experiments.tune import tune
from test_experiments_tune import SPACE  # noqa: F401 - same space and objective module

import test_experiments_tune as _tune_tests

INITDB = shutil.which("initdb") or next(iter(sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"))), None)
pytestmark = pytest.mark.skipif(INITDB is None, reason="PostgreSQL server binaries (initdb) are not installed on this machine")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def postgres_url(tmp_path_factory):
    bindir = Path(INITDB).parent
    root = tmp_path_factory.mktemp("pg")
    data = root / "data"
    as_user: list[str] = []
    if os.geteuid() == 0:
        os.chmod(root, 0o777)
        for parent in root.parents:  # the unprivileged user must reach the folder
            if str(parent).startswith(str(Path(tmp_path_factory.getbasetemp()).parent)):
                os.chmod(parent, os.stat(parent).st_mode | 0o711)
        as_user = ["runuser", "-u", "nobody", "--"]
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


def test_study_on_postgresql_continues_across_calls(tmp_path, postgres_url):
    spec = ObjectiveSpec(f"{_tune_tests.__name__}:slow_quadratic", "FrozenLake-v1", seeds=1)
    first = tune(spec, SPACE, 3, run_dir=tmp_path / "a", storage=postgres_url, study_name="pg-study")
    assert first.new_trials == 3 and len(first.trials) == 3
    again = tune(spec, SPACE, 2, run_dir=tmp_path / "b", storage=postgres_url, study_name="pg-study")
    assert again.new_trials == 2
    assert len(again.trials) == 5  # the earlier call's trials came back from the server
    assert all(t["state"] == "COMPLETE" for t in again.trials)
    assert again.best_value == max(t["value"] for t in again.trials)
