"""Optuna studies: crashes recorded, interruption loses nothing, resume, parallel workers, CLI."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest

from bellmanrl.errors import ConfigError
from bellmanrl.experiments.backends import Backend
from bellmanrl.experiments.objectives import ObjectiveSpec
from bellmanrl.experiments.spaces import space_from_dict
from bellmanrl.stats import t_interval
from bellmanrl.experiments.tune import open_storage, storage_url, tune

TESTS = Path(__file__).resolve().parent
SPACE = space_from_dict({"x": {"low": 0.0, "high": 1.0}}, "test space")


def slow_quadratic(params, seed, spec):
    """Objective for the subprocess tests: sleeps so a kill lands mid-study."""
    time.sleep(float(os.environ.get("BELLMANRL_TEST_SLEEP", "0")))
    return -((params["x"] - 0.3) ** 2) - 0.001 * seed


def crash_when_big(params, seed, spec):
    if params["x"] > 0.5:
        raise RuntimeError(f"x = {params['x']:.3f} is too big")
    return params["x"]


def _env(sleep="0"):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), env.get("PYTHONPATH", "")])
    env["BELLMANRL_TEST_SLEEP"] = sleep
    return env


def _cli(*args, sleep="0", timeout=120):
    return subprocess.run([sys.executable, "-m", "bellmanrl.cli.main", *args], env=_env(sleep),
                          capture_output=True, text=True, timeout=timeout)


def test_crashing_trial_is_recorded_as_failed_and_the_study_goes_on(tmp_path):
    spec = ObjectiveSpec(f"{__name__}:crash_when_big", "FrozenLake-v1", seeds=1)
    out = tune(spec, SPACE, 10, run_dir=tmp_path, seed=3)
    states = [t["state"] for t in out.trials]
    assert len(states) == 10 and "FAIL" in states and "COMPLETE" in states
    for t in out.trials:
        if t["state"] == "FAIL":
            assert t["params"]["x"] > 0.5 and "RuntimeError: x = " in t["error"] and t["value"] is None
        else:
            assert t["params"]["x"] <= 0.5 and t["value"] == pytest.approx(t["params"]["x"])
    complete = [t["value"] for t in out.trials if t["state"] == "COMPLETE"]
    assert out.best_value == max(complete)
    rows = (tmp_path / "trials.csv").read_text().strip().splitlines()
    assert len(rows) == 11 and "too big" in (tmp_path / "trials.csv").read_text()
    assert "failed trial" in out.summary
    for name in ("study.db", "history.png", "importance.png", "summary.txt", "settings.json", "space.toml"):
        assert (tmp_path / name).is_file(), name


def test_killed_study_loses_no_finished_trial_and_resumes(tmp_path):
    run = tmp_path / "run"
    space = tmp_path / "space.toml"
    space.write_text("[x]\nlow = 0.0\nhigh = 1.0\n")
    args = ["tune", f"{Path(__file__).stem}:slow_quadratic", "FrozenLake-v1", "--space", str(space),
            "--seeds", "1", "--run-dir", str(run), "--quiet"]
    proc = subprocess.Popen([sys.executable, "-m", "bellmanrl.cli.main", *args, "--trials", "200"], env=_env(sleep="0.1"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    url = storage_url(None, run)
    name = f"{Path(__file__).stem}_slow_quadratic-FrozenLake-v1"
    deadline = time.monotonic() + 90
    done = []
    try:
        while time.monotonic() < deadline:
            time.sleep(0.3)
            if (run / "study.db").exists():
                try:
                    study = optuna.load_study(study_name=name, storage=open_storage(url))
                except KeyError:
                    continue
                done = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
                if len(done) >= 4:
                    break
            assert proc.poll() is None, proc.stderr.read().decode()
    finally:
        proc.send_signal(signal.SIGKILL)  # the hardest interruption: no clean-up at all
        proc.wait(timeout=30)
    study = optuna.load_study(study_name=name, storage=open_storage(url))
    before = {t.number: t.value for t in study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))}
    n_before = len(study.trials)
    assert len(before) >= 4

    res = _cli(*args, "--trials", "3", "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert len(out["trials"]) == n_before + 3 and out["new_trials"] == 3
    by_number = {t["number"]: t for t in out["trials"]}
    for number, value in before.items():  # every trial finished before the kill is still there
        assert by_number[number]["state"] == "COMPLETE" and by_number[number]["value"] == value
    assert [by_number[n]["state"] for n in range(n_before, n_before + 3)] == ["COMPLETE"] * 3
    assert out["best_value"] == max(t["value"] for t in out["trials"] if t["state"] == "COMPLETE")
    assert set(out["best_params"]) == {"x"}


def test_two_local_workers_share_one_study(tmp_path):
    spec = ObjectiveSpec(f"{__name__}:slow_quadratic", "FrozenLake-v1", seeds=1)
    out = tune(spec, SPACE, 6, run_dir=tmp_path, backend=Backend("local", 2))
    assert len(out.trials) == 6 and out.new_trials == 6
    assert all(t["state"] == "COMPLETE" for t in out.trials)
    assert len({t["params"]["x"] for t in out.trials}) == 6  # the two workers did not repeat points
    again = tune(spec, SPACE, 2, run_dir=tmp_path)  # same folder: same default storage, continued
    assert len(again.trials) == 8


def test_continuing_with_another_objective_is_refused(tmp_path):
    spec = ObjectiveSpec(f"{__name__}:slow_quadratic", "FrozenLake-v1", seeds=1)
    tune(spec, SPACE, 1, run_dir=tmp_path)
    other = ObjectiveSpec(f"{__name__}:slow_quadratic", "FrozenLake-v1", seeds=2)
    with pytest.raises(ConfigError, match="another objective .*seeds"):
        tune(other, SPACE, 1, run_dir=tmp_path)


def test_postgresql_url_is_taken_as_a_storage():
    # No server (or driver) here: the URL must reach SQLAlchemy and fail as one named error.
    with pytest.raises(ConfigError, match=r"postgresql://bob:\*\*\*@127.0.0.1:9/optuna"):
        open_storage("postgresql://bob:secret@127.0.0.1:9/optuna")


def test_cli_tune_and_compare_with_q_learning(tmp_path):
    run = tmp_path / "tune"
    res = _cli("tune", "q-learning", "FrozenLake-v1", "--trials", "3", "--seeds", "2", "--episodes", "300",
               "--run-dir", str(run), "--json", "--quiet", timeout=240)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert [t["number"] for t in out["trials"]] == [0, 1, 2]
    assert {"best_params", "best_value", "trials"} <= set(out)
    values = [t["value"] for t in out["trials"] if t["state"] == "COMPLETE"]
    assert out["best_value"] == max(values) and 0.0 <= out["best_value"] <= 14 / 17 + 1e-9
    assert {"alpha", "gamma", "exploration"} <= set(out["best_params"])

    res = _cli("compare", "q-learning,sarsa", "FrozenLake-v1", "--seeds", "3", "--episodes", "300",
               "--run-dir", str(tmp_path / "cmp"), "--json", "--quiet", timeout=240)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["interval"] == "t-based 95%" and [r["algo"] for r in out["rows"]] == ["q-learning", "sarsa"]
    for row in out["rows"]:
        iv = t_interval(row["values"])
        assert row["seeds"] == 3 and row["mean"] == pytest.approx(iv.mean)
        assert row["ci95"] == pytest.approx([iv.low, iv.high])
    assert (tmp_path / "cmp" / "curves.png").is_file()


def test_cli_errors_are_one_line(tmp_path):
    res = _cli("tune", "no-such-algo", "FrozenLake-v1", "--trials", "1", "--run-dir", str(tmp_path))
    assert res.returncode == 2 and res.stderr.startswith("bellmanrl: error: unknown algorithm")
    assert "Traceback" not in res.stderr
    res = _cli("compare", "q-learning", "NoSuchEnv-v0", "--run-dir", str(tmp_path))
    assert res.returncode == 2 and "unknown environment" in res.stderr and "Traceback" not in res.stderr
