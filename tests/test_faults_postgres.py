"""`tune` on a PostgreSQL server, SIGKILLed mid-study: no finished trial lost, the study resumes.

The same fault as the SQLite test in ``test_experiments_tune.py``, on the storage a team shares
between machines. The server is a throwaway one (``tests/postgres_server.py``).
"""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest

from bellmanrl.experiments.tune import open_storage
from postgres_server import AVAILABLE, MISSING, postgres_server
from test_experiments_tune import _cli, _env

pytestmark = [pytest.mark.skipif(not AVAILABLE, reason=MISSING), pytest.mark.slow]


@pytest.fixture(scope="module")
def postgres_url(tmp_path_factory):
    root = tmp_path_factory.mktemp("pgkill")
    with postgres_server(root, Path(tmp_path_factory.getbasetemp()).parent) as url:
        yield url


def _trials(url: str, name: str):
    try:
        return optuna.load_study(study_name=name, storage=open_storage(url)).trials
    except KeyError:  # the study is not created yet
        return []


def test_tune_on_postgresql_sigkilled_mid_study_keeps_every_finished_trial(tmp_path, postgres_url):
    space = tmp_path / "space.toml"
    space.write_text("[x]\nlow = 0.0\nhigh = 1.0\n")
    name = "killed-on-postgres"
    args = ["tune", "test_experiments_tune:slow_quadratic", "FrozenLake-v1", "--space", str(space), "--seeds", "1",
            "--storage", postgres_url, "--study", name, "--quiet"]
    proc = subprocess.Popen([sys.executable, "-m", "bellmanrl.cli.main", *args, "--run-dir", str(tmp_path / "a"),
                             "--trials", "200"], env=_env(sleep="0.1"), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    done = []
    try:
        deadline = time.monotonic() + 90
        while len(done) < 4:
            assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read().decode()[-800:]
            time.sleep(0.2)
            done = [t for t in _trials(postgres_url, name) if t.state == optuna.trial.TrialState.COMPLETE]
    finally:
        proc.send_signal(signal.SIGKILL)  # no clean-up: the server still holds what was committed
        proc.wait(timeout=30)
    before = {t.number: (t.params, t.value) for t in _trials(postgres_url, name)
              if t.state == optuna.trial.TrialState.COMPLETE}
    n_before = len(_trials(postgres_url, name))
    assert len(before) >= 4

    res = _cli(*args, "--run-dir", str(tmp_path / "b"), "--trials", "3", "--json")  # another folder, same study
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["new_trials"] == 3 and len(out["trials"]) == n_before + 3
    numbers = [t["number"] for t in out["trials"]]
    assert sorted(numbers) == list(range(n_before + 3))  # no trial lost, none duplicated
    by_number = {t["number"]: t for t in out["trials"]}
    for number, (params, value) in before.items():
        assert by_number[number]["state"] == "COMPLETE"
        assert by_number[number]["value"] == value and by_number[number]["params"] == params
    assert [by_number[n]["state"] for n in range(n_before, n_before + 3)] == ["COMPLETE"] * 3
    # What the kill interrupted is never reported as a result: RUNNING (until its heartbeat goes
    # stale) or FAIL, never COMPLETE with a value.
    for t in out["trials"][:n_before]:
        if t["number"] not in before:
            assert t["state"] in ("RUNNING", "FAIL") and t["value"] is None
    assert out["best_value"] == max(t["value"] for t in out["trials"] if t["state"] == "COMPLETE")
