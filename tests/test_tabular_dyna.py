"""Dyna-Q, Dyna-Q+ and prioritized sweeping on the Dyna maze (Sutton & Barto Example 8.1, Fig. 8.2),
their pure pieces by hand, and the learn CLI's new options (one SARSA update replayed from a table)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from bellmanrl.envs import make_mdp
from bellmanrl.errors import ConfigError
from bellmanrl.tabular import TabularConfig, learn
from bellmanrl.tabular.dyna import dyna_q_plus_bonus, q_planning_update
from bellmanrl.tabular.prioritized_sweeping import priority

MAZE = "bellmanrl/DynaMaze-v0"


def test_pure_pieces_by_hand():
    Q = [[0.0, 0.0], [0.5, 1.0]]
    model = {(0, 1): (0.0, 1, False)}
    # Q(0,1) = 0 + 0.1 (0 + 0.95 * 1.0 - 0) = 0.095
    q_planning_update(Q, model, 0, 1, 0.95, 0.1)
    assert Q[0][1] == pytest.approx(0.095)
    # with Dyna-Q+'s bonus kappa sqrt(tau) = 0.01 * sqrt(100) = 0.1 added to the reward
    assert dyna_q_plus_bonus(0.01, 100) == pytest.approx(0.1)
    q_planning_update(Q, model, 0, 1, 0.95, 0.1, bonus=0.1)
    assert Q[0][1] == pytest.approx(0.095 + 0.1 * (0.1 + 0.95 - 0.095))
    # |r + discount max Q(s') - Q(s, a)| = |1 + 0.5 * 2 - 0.5| = 1.5
    assert priority(0.5, 1.0, 0.5, [2.0, -1.0]) == pytest.approx(1.5)


def test_dyna_maze_model():
    m = make_mdp(MAZE)
    assert m.n_states == 47 and m.gamma == 0.95 and m.terminal.sum() == 1
    # the shortest path from S to G takes 14 steps: V*(S) = 0.95 ** 13
    from bellmanrl.tabular.exact import optimal_values, start_value

    assert start_value(m, optimal_values(m, 0.95)) == pytest.approx(0.95 ** 13)


@pytest.mark.parametrize("path,seeds", [("fast", 30), ("generic", 5)])
def test_fig_8_2_more_planning_learns_in_fewer_episodes(path, seeds):
    steps = {}
    for n in (0, 5, 50):
        res = learn("dyna-q", MAZE, TabularConfig(episodes=30, planning_steps=n, alpha=0.1, epsilon=0.1), seeds=seeds,
                    path=path)
        assert res.path == path
        steps[n] = res.lengths.mean(axis=0)
    # total real steps over the 30 episodes falls as planning grows
    totals = {n: steps[n].sum() for n in steps}
    assert totals[50] < totals[5] < totals[0], totals
    # episode 3 (after two real episodes): n = 50 is near the shortest path (14), n = 0 still wanders
    assert steps[50][2] < 40 and steps[0][2] > 200
    # first episode with a (mean) length under 25 steps
    first = {n: int(np.argmax(steps[n] < 25)) for n in steps}
    assert first[50] < first[5] < first[0], first


def test_dyna_q_plus_and_prioritized_sweeping_solve_the_maze():
    for algo, n, path in (("dyna-q-plus", 5, "fast"), ("dyna-q-plus", 5, "generic"), ("prioritized-sweeping", 5, "fast"),
                          ("prioritized-sweeping", 5, "generic")):
        res = learn(algo, MAZE, TabularConfig(episodes=40, planning_steps=n, alpha=0.1, epsilon=0.1), seeds=3,
                    path=path)
        # the last episodes take about the shortest path (14 steps) plus epsilon's detours
        assert res.lengths[:, -5:].mean() < 22, algo
        assert res.lengths[:, :3].mean() > 100, algo
    # prioritized sweeping learns only by planning: with no planning steps nothing changes
    for path in ("fast", "generic"):
        res = learn("prioritized-sweeping", MAZE, TabularConfig(episodes=2, planning_steps=0), path=path)
        assert np.all(res.Q == 0.0)
    with pytest.raises(ConfigError, match="exact model"):
        learn("prioritized-sweeping", "bellmanrl/BlockingMaze-v0", TabularConfig(episodes=1), path="fast")


def run_cli(capsys, *args):
    """``bellmanrl ARGS`` in this process: (exit status, stdout, stderr)."""
    from bellmanrl.cli.main import main

    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_learn_cli_replays_one_sarsa_update_from_a_table():
    # end to end, in a subprocess, as a student types it
    out = subprocess.run([sys.executable, "-m", "bellmanrl", "learn", "sarsa", "examples/models/sarsa_step.toml",
                          "--q-init-file", "examples/tables/sarsa_step_q.json", "--episodes", "1", "--max-steps", "1",
                          "--alpha", "0.1", "--epsilon", "0", "--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["Q"][0][0] == pytest.approx(0.81)


def test_learn_cli_new_algorithms_and_errors(tmp_path, capsys):
    code, out, err = run_cli(capsys, "learn", "dyna-q", MAZE, "--planning-steps", "10", "--episodes", "10", "--json")
    assert code == 0, err
    assert json.loads(out)["config"]["planning_steps"] == 10
    code, out, err = run_cli(capsys, "learn", "off-policy-mc", "bellmanrl/Blackjack-v0", "--ordinary", "--episodes",
                             "2000", "--epsilon", "0.3", "--json")
    assert code == 0 and json.loads(out)["config"]["importance_sampling"] == "ordinary"
    bad = tmp_path / "q.json"
    bad.write_text("[[1, 2], [3]]")
    code, out, err = run_cli(capsys, "learn", "q-learning", MAZE, "--q-init-file", str(bad), "--episodes", "1")
    assert code == 2 and "equal-length rows" in err
    np.save(tmp_path / "q.npy", np.full((47, 4), 0.5))
    code, out, err = run_cli(capsys, "learn", "q-learning", MAZE, "--q-init-file", str(tmp_path / "q.npy"),
                             "--episodes", "1", "--max-steps", "1", "--json")
    assert code == 0 and 0.5 in np.asarray(json.loads(out)["Q"])
    code, out, err = run_cli(capsys, "learn", "td-lambda", "bellmanrl/RandomWalk-v0", "--online", "--trace",
                             "replacing", "--episodes", "5", "--json")
    assert code == 0 and json.loads(out)["algo"] == "td-lambda-online"
    code, out, err = run_cli(capsys, "learn", "sarsa", MAZE, "--online", "--episodes", "1")
    assert code == 2 and "--online is an option of td-lambda" in err


def test_changing_maze_changes():
    from bellmanrl.envs.sutton_barto import ChangingMazeEnv

    env = ChangingMazeEnv("blocking", change_after=2)
    s, _ = env.reset(seed=0)
    assert env.step(3)[0] == s - 9  # up from S
    env.step(3)  # now at row 3's wall: two steps taken, the map changes
    assert env._phase() == 1 and env.reset(seed=1)[0] == s and env._phase() == 0


def test_fig_8_4_dyna_q_plus_gets_round_the_blocking_wall_faster():
    """Blocking maze, 3000 steps, wall moved after 1000: cumulative reward of Dyna-Q+ above Dyna-Q."""
    reward = {}
    for algo in ("dyna-q", "dyna-q-plus"):
        cfg = TabularConfig(episodes=240, planning_steps=50, alpha=1.0, epsilon=0.1, gamma=0.95, kappa=1e-3)
        res = learn(algo, "bellmanrl/BlockingMaze-v0", cfg, seeds=2)
        assert res.path == "generic" and res.mdp is None
        got = []
        for lengths, returns in zip(res.lengths, res.returns):
            n = int(np.searchsorted(np.cumsum(lengths), 3000))
            assert n < len(lengths)  # the run covered 3000 steps
            got.append(returns[:n].sum())
        reward[algo] = np.mean(got)
    assert reward["dyna-q-plus"] > reward["dyna-q"] + 40, reward
