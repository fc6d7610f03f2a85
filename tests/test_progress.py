"""Progress of long work: the reporter itself, and every long command's status lines off a terminal."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import time

import pytest

from bellmanrl.errors import ConfigError
from bellmanrl.progress import INTERVAL_ENV, Progress, progress_interval


# ---------------------------------------------------------------------- the reporter


def test_lines_off_a_terminal_carry_count_rate_fields_and_time_left():
    out = io.StringIO()
    p = Progress("train ppo CartPole-v1", total=10_000, unit="step", interval=0.0, stream=out, tty=False)
    p.update(2_500, episodes=12, ret=21.5)
    p.close(10_000, episodes=50, ret=80.25)
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "\r" not in out.getvalue()
    assert lines[0].startswith("train ppo CartPole-v1: 2,500/10,000 steps (25.0%) | ")
    assert re.search(r"\| [\d,.]+ steps/s \| episodes 12 \| ret 21\.5 \| \d+ s, ~\d+ s left$", lines[0])
    assert lines[1].startswith("train ppo CartPole-v1: 10,000/10,000 steps (100.0%)") and lines[1].endswith(", done")
    assert "ret 80.25" in lines[1]


def test_rate_counts_from_the_initial_units_of_a_resumed_run():
    out = io.StringIO()
    p = Progress("r", total=100, initial=50, interval=0.0, stream=out, tty=False)
    time.sleep(0.01)
    p.update(50)  # nothing done in this segment yet: no rate, no estimate
    assert "steps/s" not in out.getvalue() and "left" not in out.getvalue()
    p.update(60)
    assert "steps/s" in out.getvalue().splitlines()[-1]


def test_quick_work_writes_nothing_and_quiet_writes_nothing_at_all():
    out = io.StringIO()
    p = Progress("solve", unit="iteration", interval=60.0, stream=out, tty=False)
    for k in range(1000):
        p.update(k, residual=1.0 / (k + 1))
    p.close()
    assert out.getvalue() == ""  # finished within the interval: silent
    quiet = Progress("solve", interval=0.0, stream=out, tty=False, quiet=True, heartbeat=True)
    quiet.update(5)
    quiet.note("an event")
    quiet.close(6)
    assert out.getvalue() == ""


def test_notes_are_written_at_once_and_singular_units_read_right():
    out = io.StringIO()
    p = Progress("maintenance compare", unit="row", interval=0.0, stream=out, tty=False, rate=False)
    p.note("  corrective: 0.1 s")
    p.update(1)
    p.update(2)
    lines = out.getvalue().splitlines()
    assert lines[0] == "  corrective: 0.1 s"
    assert lines[1].startswith("maintenance compare: 1 row | ") and lines[2].startswith("maintenance compare: 2 rows | ")
    assert "rows/s" not in out.getvalue()


def test_heartbeat_reports_while_the_caller_is_busy_in_one_call():
    out = io.StringIO()
    with Progress("learn q-learning FrozenLake", unit="episode", initial=None, interval=0.0, stream=out, tty=False,
                  heartbeat=True, rate=False) as p:
        p.update(seeds=2)
        time.sleep(0.8)  # a compiled kernel that runs every episode in one call
        p.close(4000, env_steps=123_456)
    lines = out.getvalue().splitlines()
    running = [ln for ln in lines if ln.startswith("learn q-learning FrozenLake: running | seeds 2 | ")]
    assert len(running) >= 2  # the update's own line, then the thread's while the caller slept
    assert lines[-1].startswith("learn q-learning FrozenLake: 4,000 episodes | seeds 2 | env steps 123,456 | ")
    assert lines[-1].endswith("done")


def test_a_terminal_gets_a_tqdm_bar_not_status_lines():
    out = io.StringIO()
    p = Progress("train dqn CartPole-v1", total=100, interval=0.0, stream=out, tty=True)
    p.update(40, ret=12.0)
    p.close(100)
    text = out.getvalue()
    assert "\r" in text and "train dqn CartPole-v1" in text and "100/100" in text
    assert "steps (" not in text  # not the plain status line
    out = io.StringIO()
    p = Progress("learn", unit="episode", initial=None, interval=0.0, stream=out, tty=True)
    assert out.getvalue() == "\rlearn: running, 00:00"  # no count to show while one call runs
    p.close(4000, seeds=2)
    last = out.getvalue().rsplit("\r", 1)[-1]
    assert last.startswith("learn: 4000episode [00:00") and "seeds=2" in last


def test_update_costs_nothing_measurable_when_no_line_is_due():
    p = Progress("hot loop", total=10**7, interval=3600.0, stream=io.StringIO(), tty=False)
    n = 200_000
    t0 = time.perf_counter()
    for k in range(n):
        p.update(k)
    per_call = (time.perf_counter() - t0) / n
    assert per_call < 3e-6, f"{per_call * 1e9:.0f} ns per update"  # about 0.3 us on a laptop core
    p.close()


def test_interval_comes_from_the_environment_and_bad_values_are_named(monkeypatch):
    monkeypatch.setenv(INTERVAL_ENV, "2.5")
    assert progress_interval() == 2.5
    monkeypatch.delenv(INTERVAL_ENV)
    assert progress_interval() == 10.0
    for bad in ("soon", "-1", "inf"):
        monkeypatch.setenv(INTERVAL_ENV, bad)
        with pytest.raises(ConfigError, match=INTERVAL_ENV):
            progress_interval()


# ---------------------------------------------------------------------- the commands, stderr piped

SOLVE = ["solve", "bellmanrl/FrozenLake-v0", "--gamma", "0.99"]
LEARN = ["learn", "q-learning", "bellmanrl/FrozenLake-v0", "--episodes", "300", "--seeds", "2"]
TUNE = ["tune", "q-learning", "bellmanrl/FrozenLake-v0", "--trials", "2", "--seeds", "1", "--episodes", "100"]
COMPARE = ["compare", "q-learning,sarsa", "bellmanrl/FrozenLake-v0", "--seeds", "1", "--episodes", "100"]
MAINTENANCE = ["maintenance", "compare", "--episodes", "3", "--seeds", "1", "--no-learners"]
TRAIN = ["train", "ppo", "--env", "CartPole-v1", "--timesteps", "512", "--set", "n_steps=64", "--set", "n_envs=2",
         "--set", "batch_size=64", "--set", "hidden=[16]", "--no-tensorboard", "--checkpoint-every", "0"]

COMMANDS = {
    "solve": (SOLVE, r"^solve value-iteration bellmanrl/FrozenLake-v0: [\d,]+ iterations \| .*residual "),
    "learn": (LEARN, r"^learn q-learning bellmanrl/FrozenLake-v0: 600 episodes \| seeds 2 \| .*final return .*done$"),
    "tune": (TUNE, r"^tune q-learning bellmanrl/FrozenLake-v0: 2/2 trials \(100\.0%\) \| best "),
    "compare": (COMPARE, r"^compare q-learning,sarsa bellmanrl/FrozenLake-v0: 2/2 seeds \(100\.0%\)"),
    "maintenance compare": (MAINTENANCE, r"^maintenance compare \(1 machine\): 5 rows \| "),
    "train": (TRAIN, r"^train ppo CartPole-v1: 512/512 steps \(100\.0%\) \| [\d,]+ steps/s \| episodes \d+ \| return "),
}


def _with_dirs(name: str, args: list[str], tmp_path) -> list[str]:
    if name in ("tune", "compare", "train"):
        return [*args, "--run-dir", str(tmp_path / "out")]
    return list(args)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "train" else n for n in COMMANDS])
def test_status_lines_appear_when_stderr_is_a_pipe(name, tmp_path):
    args, pattern = COMMANDS[name]
    env = dict(os.environ, PYTHONWARNINGS="ignore", **{INTERVAL_ENV: "0"})
    p = subprocess.run([sys.executable, "-m", "bellmanrl", *_with_dirs(name, args, tmp_path)], cwd=tmp_path,
                       capture_output=True, text=True, env=env, timeout=240)
    assert p.returncode == 0, p.stderr
    assert any(re.search(pattern, line) for line in p.stderr.splitlines()), p.stderr
    assert "\r" not in p.stderr  # no bar redrawn with carriage returns into a log
    assert not re.search(pattern, p.stdout, re.M)  # stdout keeps the result alone


@pytest.mark.parametrize("name", [n for n in COMMANDS if n != "train"])
def test_quiet_removes_the_status_lines(name, tmp_path, capsys, monkeypatch):
    from bellmanrl.cli.main import main

    monkeypatch.setenv(INTERVAL_ENV, "0")
    monkeypatch.chdir(tmp_path)
    args, pattern = COMMANDS[name]
    capsys.readouterr()
    assert main([*_with_dirs(name, args, tmp_path), "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert not re.search(pattern.lstrip("^").split(":")[0], err), err
    assert out  # the result itself still prints


def test_quiet_removes_the_status_lines_of_train(tmp_path, capsys, monkeypatch):
    from bellmanrl.cli.main import main

    monkeypatch.setenv(INTERVAL_ENV, "0")
    args, pattern = COMMANDS["train"]
    assert main([*_with_dirs("train", args, tmp_path), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "train ppo CartPole-v1:" not in err
    capsys.readouterr()
    assert main([*_with_dirs("train", args, tmp_path / "loud")]) == 0  # the same run without --quiet does report
    assert "train ppo CartPole-v1: 512/512 steps" in capsys.readouterr().err


# ---------------------------------------------------------------------- the planning solvers' hook


def test_solvers_call_back_once_per_iteration_with_the_residual_they_record():
    from bellmanrl.envs import make_mdp
    from bellmanrl.planning import evaluate_policy, modified_policy_iteration, policy_iteration, value_iteration

    lake = make_mdp("bellmanrl/FrozenLake-v0").with_gamma(0.9)
    book = make_mdp("bellmanrl/RussellNorvig4x3-v0", terminal_utilities=True)  # value iteration's first backup
    cases = [(lake, value_iteration), (book, value_iteration), (lake, policy_iteration),
             (lake, modified_policy_iteration), (lake, lambda m, callback: evaluate_policy(m, [0] * m.n_states, callback=callback))]
    for mdp, solver in cases:
        calls = []
        res = solver(mdp, callback=lambda k, r: calls.append((k, r)))
        assert [k for k, _ in calls] == list(range(1, len(calls) + 1))
        assert res.iterations > 0 and [r for _, r in calls] == list(res.residuals)


def test_failed_work_ends_without_a_done_line():
    out = io.StringIO()
    with pytest.raises(ConfigError):
        with Progress("learn", initial=None, interval=0.0, stream=out, tty=False, heartbeat=True) as p:
            p.update(seeds=1)
            raise ConfigError("bad input found mid-way")
    assert out.getvalue().splitlines() == ["learn: running | seeds 1 | 0 s"]
