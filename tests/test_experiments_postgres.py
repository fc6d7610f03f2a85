"""A study on a real PostgreSQL server continues across calls, as one on SQLite does.

The server is a throwaway one started for this module (``tests/postgres_server.py``: the
``pgserver`` package of the test extra, else a system ``initdb``) and removed afterwards.
"""

from pathlib import Path

import pytest

from bellmanrl.experiments.objectives import ObjectiveSpec
from bellmanrl.experiments.tune import tune
from postgres_server import AVAILABLE, MISSING, postgres_server
from test_experiments_tune import SPACE  # noqa: F401 - same space and objective module

import test_experiments_tune as _tune_tests

pytestmark = [pytest.mark.skipif(not AVAILABLE, reason=MISSING), pytest.mark.slow]  # a server start: seconds


@pytest.fixture(scope="module")
def postgres_url(tmp_path_factory):
    root = tmp_path_factory.mktemp("pg")
    with postgres_server(root, Path(tmp_path_factory.getbasetemp()).parent) as url:
        yield url


def test_study_on_postgresql_continues_across_calls(tmp_path, postgres_url):
    spec = ObjectiveSpec(f"{_tune_tests.__name__}:slow_quadratic", "FrozenLake-v1", seeds=1)
    first = tune(spec, SPACE, 3, run_dir=tmp_path / "a", storage=postgres_url, study_name="pg-study")
    assert first.new_trials == 3 and len(first.trials) == 3
    again = tune(spec, SPACE, 2, run_dir=tmp_path / "b", storage=postgres_url, study_name="pg-study")
    assert again.new_trials == 2
    assert len(again.trials) == 5  # the earlier call's trials came back from the server
    assert all(t["state"] == "COMPLETE" for t in again.trials)
    assert again.best_value == max(t["value"] for t in again.trials)
