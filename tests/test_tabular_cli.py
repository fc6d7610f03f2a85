"""End to end: `bellmanrl learn` and `bellmanrl predict` in a subprocess, and the offline reader."""

import json
import subprocess
import sys

import pytest

from bellmanrl.errors import ModelFileError
from bellmanrl.tabular.offline import parse_episodes, predict_offline


def cli(*args, check=True):
    """The real command in a subprocess (end-to-end tier)."""
    proc = subprocess.run([sys.executable, "-m", "bellmanrl.cli.main", *args], capture_output=True, text=True, timeout=300)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


class _Done:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def main_in_process(capsys):
    """The same entry point called in this process (no interpreter start-up per call)."""
    from bellmanrl.cli.main import main

    def call(*args, check=True):
        capsys.readouterr()
        try:
            rc = main(list(args))
        except SystemExit as exc:  # argparse errors
            rc = exc.code
        out, err = capsys.readouterr()
        if check:
            assert rc == 0, err
        return _Done(rc, out, err)

    return call


def test_learn_json_and_plot(tmp_path):
    png = tmp_path / "curve.png"
    proc = cli("learn", "q-learning", "FrozenLake-v1", "--episodes", "3000", "--seeds", "2", "--gamma", "0.99",
               "--alpha", "0.1", "--json", "--plot", str(png))
    out = json.loads(proc.stdout)
    for key in ("Q", "V", "policy", "episodes", "env_steps", "wall_seconds", "compile_seconds", "final_returns"):
        assert key in out
    assert out["episodes"] == 3000 and len(out["final_returns"]) == 2 and out["path"] == "fast"
    assert len(out["Q"]) == 16 and len(out["Q"][0]) == 4 and len(out["policy"]) == 16
    assert 0.0 < out["greedy_start_value"] <= out["optimal_start_value"] + 1e-9
    assert png.stat().st_size > 10_000


def test_learn_human_output_on_generic_path(main_in_process):
    proc = main_in_process("learn", "sarsa", "FrozenLake-v1", "--episodes", "200", "--path", "generic", "--epsilon", "0.2",
               "--exploration", "epsilon-greedy", "--env-kwarg", "is_slippery=false")
    assert "sarsa on the generic path" in proc.stdout
    assert "steps/s" in proc.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["learn", "q-learnin", "FrozenLake-v1"], "unknown tabular algorithm"),
        (["learn", "q-learning", "NoSuchEnv-v0"], "NoSuchEnv-v0"),
        (["learn", "q-learning", "CartPole-v1"], "continuous"),
        (["learn", "q-learning", "FrozenLake-v1", "--alpha", "0"], "alpha must lie in (0, 1]"),
        (["learn", "q-learning", "FrozenLake-v1", "--epsilon", "-0.5"], "epsilon must be non-negative"),
    ],
)
def test_learn_bad_input_is_one_line(main_in_process, args, message):
    proc = main_in_process(*args, check=False)
    assert proc.returncode != 0
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


EPISODES = [[["A", 0], ["B", 0], ["C", 1]], [["A", 0], ["C", 1]], [["B", 2], ["A", 0], ["B", 0], ["C", -1]]]


def test_predict_by_hand(tmp_path, main_in_process):
    cli = main_in_process
    f = tmp_path / "eps.json"
    f.write_text(json.dumps(EPISODES))
    out = json.loads(cli("predict", "mc-first-visit", "--episodes-file", str(f), "--json").stdout)
    # first-visit returns, gamma 1: A: 1, 1, -1 -> 1/3 ; B: 1, 1 (first visit of ep 3: 2+0+0-1) -> 1 ; C: 1, 1, -1
    assert out["V"] == pytest.approx({"A": 1 / 3, "B": 1.0, "C": 1 / 3})
    every = json.loads(cli("predict", "mc-every-visit", "--episodes-file", str(f), "--json").stdout)
    # every-visit adds B's second visit in episode 3 (return -1): B = (1 + 1 - 1) / 3
    assert every["V"]["B"] == pytest.approx(1 / 3)
    td = json.loads(cli("predict", "td0", "--episodes-file", str(f), "--alpha", "0.5", "--json").stdout)
    # hand TD(0), alpha 0.5, gamma 1, V = 0: ep1 A 0, B 0, C .5 ; ep2 A .25, C .75 ; ep3 B 1.125, A .6875, B .9375, C -.125
    assert td["V"] == pytest.approx({"A": 0.6875, "B": 0.9375, "C": -0.125})
    human = cli("predict", "td0", "--episodes-file", str(f), "--gamma", "0.9").stdout
    assert "state" in human and "A" in human


def test_predict_with_actions_and_integer_states():
    res = predict_offline(parse_episodes([[[0, "right", 0], [1, "right", 1]], [[1, "left", 0], [0, "right", 0],
                                                                              [1, "right", 1]]]), "mc-every-visit",
                          gamma=0.5)
    # state 1 returns: 1 ; 0 + 0.5*(0 + 0.5*1) = 0.25 ; 1 -> mean 0.75 ; state 0: 0.5, 0.5 -> 0.5
    assert res.V == pytest.approx({0: 0.5, 1: 0.75})


@pytest.mark.parametrize(
    "data, where",
    [
        ({"episodes": []}, "list of episodes"),
        ([[["A", 0]], []], "episode 2 must be a non-empty"),
        ([[["A", 0], ["B"]]], "episode 1, step 2"),
        ([[["A", 0]], [["A", 0], ["B", "x"]]], "episode 2, step 2: reward"),
        ([[[1.5, 0]]], "episode 1, step 1: state"),
        ([[["A", 0], ["B", "go", 1]]], "episode 1, step 2: has 3 entries"),
    ],
)
def test_malformed_episodes_name_episode_and_step(data, where):
    with pytest.raises(ModelFileError, match=where.replace("(", r"\(")):
        parse_episodes(data, "f.json")


def test_predict_bad_file_is_one_line(tmp_path, main_in_process):
    f = tmp_path / "bad.json"
    f.write_text('[[["A", 0], ["B", null]]]')
    proc = cli("predict", "td0", "--episodes-file", str(f), check=False)  # the real command, once
    assert proc.returncode == 2
    assert "episode 1, step 2" in proc.stderr and "Traceback" not in proc.stderr
    run = main_in_process
    f.write_text("[[")
    proc = run("predict", "td0", "--episodes-file", str(f), check=False)
    assert proc.returncode == 2 and "not valid JSON" in proc.stderr
    proc = run("predict", "td0", "--episodes-file", str(f), "--alpha", "3", check=False)
    assert proc.returncode == 2
