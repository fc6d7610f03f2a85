"""Every lecture number through the command line, with the commands of docs/tutorials/lecture-examples.md."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from bellmanrl.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


def solve(capsys, *argv):
    code = main(["solve", *argv])
    return code, capsys.readouterr().out


def solve_json(capsys, *argv):
    code, out = solve(capsys, *argv, "--json")
    assert code == 0
    d = json.loads(out)
    return d, {lab: i for i, lab in enumerate(d["state_labels"])}


def example(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ---------------------------------------------------------------------- Russell & Norvig, utility convention
RN_UTILITY = ("bellmanrl/RussellNorvig4x3-v0", "--env-kwarg", "living_reward=0", "--env-kwarg",
              "terminal_utilities=true", "--gamma", "0.9", "--show-k", "2,3")


def test_russell_norvig_utility_convention_prints_the_lecture_sweeps(capsys):
    """V_2(<3,3>) = 0.72, V_3(<2,3>) = 0.5184, V_3(<3,2>) = 0.4284, V_3(<3,3>) = 0.7848."""
    code, out = solve(capsys, *RN_UTILITY)
    assert code == 0
    v2 = out.split("v_2:\n")[1].split("v_3:")[0]
    v3 = out.split("v_3:\n")[1].split("values:")[0]
    assert v2.splitlines()[0].split() == ["0.0000", "0.0000", "0.7200", "1.0000"]
    assert v3.splitlines()[0].split() == ["0.0000", "0.5184", "0.7848", "1.0000"]
    assert v3.splitlines()[1].split() == ["0.0000", "#", "0.4284", "-1.0000"]
    assert "utility convention" in out
    d, L = solve_json(capsys, *RN_UTILITY[:-1], "0,1,2,3")
    vk = d["v_k"]
    assert vk["2"][L["(3,3)"]] == pytest.approx(0.72, abs=1e-15)
    assert vk["3"][L["(2,3)"]] == pytest.approx(0.5184, abs=1e-15)
    assert vk["3"][L["(3,2)"]] == pytest.approx(0.4284, abs=1e-15)
    assert vk["3"][L["(3,3)"]] == pytest.approx(0.7848, abs=1e-15)
    assert vk["1"][L["(4,3)"]] == 1.0 and vk["0"][L["(4,3)"]] == 0.0  # U_1 = R, from U_0 = 0
    assert d["V"][L["(4,3)"]] == 1.0 and d["V"][L["(4,2)"]] == -1.0


def test_russell_norvig_default_convention_side_by_side(capsys):
    """Terminal value 0, reward on the incoming transition: v_1(<3,3>) = 0.8, v_2(<3,3>) = 0.872."""
    d, L = solve_json(capsys, "bellmanrl/RussellNorvig4x3-v0", "--env-kwarg", "living_reward=0", "--gamma", "0.9",
                      "--show-k", "1,2")
    assert d["v_k"]["1"][L["(3,3)"]] == pytest.approx(0.8, abs=1e-15)
    assert d["v_k"]["2"][L["(3,3)"]] == pytest.approx(0.872, abs=1e-15)
    # with living reward 0 every value comes from an exit: the utility convention discounts it once more
    # (gamma U on the way in instead of the reward R), so V_utility = gamma V_default off the terminals
    u, Lu = solve_json(capsys, "bellmanrl/RussellNorvig4x3-v0", "--env-kwarg", "living_reward=0", "--env-kwarg",
                       "terminal_utilities=true", "--gamma", "0.9", "--theta", "1e-12")
    open_ = [i for i, lab in enumerate(d["state_labels"]) if lab not in ("(4,3)", "(4,2)")]
    full, _ = solve_json(capsys, "bellmanrl/RussellNorvig4x3-v0", "--env-kwarg", "living_reward=0", "--gamma", "0.9",
                         "--theta", "1e-12")
    np.testing.assert_allclose(np.array(u["V"])[open_], 0.9 * np.array(full["V"])[open_], atol=1e-9)


def test_russell_norvig_utilities_at_gamma_one_are_unchanged(capsys):
    d, L = solve_json(capsys, "bellmanrl/RussellNorvig4x3-v0", "--algo", "policy-iteration")
    assert d["V"][L["(1,1)"]] == pytest.approx(0.705, abs=5e-4) and d["V"][L["(3,3)"]] == pytest.approx(0.918, abs=5e-4)


# ---------------------------------------------------------------------- the robot grid
def test_robot_grid_default_is_the_notes_variant(capsys):
    """Goal L9: v(L8) = 1, v(L7) = 0.9, v(L2) = 0.81."""
    d, L = solve_json(capsys, "bellmanrl/RobotGrid3x3-v0")
    assert d["V"][L["L8"]] == pytest.approx(1.0) and d["V"][L["L7"]] == pytest.approx(0.9)
    assert d["V"][L["L2"]] == pytest.approx(0.81) and d["V"][L["L9"]] == 0.0


def test_robot_grid_utility_convention(capsys):
    """The goal holds v = 1.11, so its neighbour gets 0.9 x 1.11 = 0.999 ~ 1, then 0.9 and 0.81 further away."""
    d, L = solve_json(capsys, "bellmanrl/RobotGrid3x3-v0", "--env-kwarg", "terminal_utilities=true",
                      "--env-kwarg", "goal_reward=1.11")
    assert d["V"][L["L9"]] == pytest.approx(1.11)
    assert d["V"][L["L8"]] == pytest.approx(0.999) and d["V"][L["L7"]] == pytest.approx(0.8991)
    d, L = solve_json(capsys, "bellmanrl/RobotGrid3x3-v0", "--env-kwarg", "terminal_utilities=true",
                      "--env-kwarg", f"goal_reward={1 / 0.9!r}")
    assert [d["V"][L[k]] for k in ("L8", "L7", "L2")] == pytest.approx([1.0, 0.9, 0.81], abs=1e-12)


# ---------------------------------------------------------------------- FrozenLake
def test_frozenlake_lecture_policy_evaluation_tables(capsys):
    d, _ = solve_json(capsys, "bellmanrl/FrozenLake-v0", "--gamma", "1", "--algo", "evaluate", "--policy",
                      "RLDU L.R. UDU. .RD.", "--show-k", "1,2,3", "--theta", "1e-10")
    v1, v2, v3 = (np.array(d["v_k"][k]) for k in "123")
    np.testing.assert_allclose(v1, np.eye(16)[14] / 3, atol=1e-15)
    np.testing.assert_allclose(v2, np.eye(16)[13] / 9 + np.eye(16)[14] * 4 / 9, atol=1e-15)
    np.testing.assert_allclose(v3, np.eye(16)[9] / 27 + np.eye(16)[13] * 5 / 27 + np.eye(16)[14] * 14 / 27, atol=1e-15)
    # the policy the README used agrees up to k = 2 only: at k = 3 it puts 1/27 on state 6
    d, _ = solve_json(capsys, "bellmanrl/FrozenLake-v0", "--gamma", "1", "--algo", "evaluate", "--policy",
                      "LUUU L.L. UDL. .RD.", "--show-k", "3", "--theta", "1e-10")
    assert d["v_k"]["3"][6] == pytest.approx(1 / 27) and d["v_k"]["3"][9] != pytest.approx(1 / 27)


def test_frozenlake_careful_to_careful_plus(capsys):
    assert example("frozenlake_lecture").main() == 0
    out = capsys.readouterr().out
    assert "'Careful' LUUULLULUDLLLRRL" in out and "gamma 0.99: V_pi(start) = 0.4079" in out
    assert "'Careful+' = greedy in Careful's Q: LUUULLLLUDLLLRDL" in out and "states [6, 14] change" in out
    assert "V_pi(start) = 0.5420" in out and "-> optimal" in out
    assert "     14   0.57   0.76   0.71   0.67" in out  # Careful's Q row of state 14 (L D R U)
    assert "     14   0.73   0.86   0.82   0.78" in out  # Careful+'s
    d, _ = solve_json(capsys, "bellmanrl/FrozenLake-v0", "--gamma", "0.99", "--algo", "evaluate", "--policy",
                      "LUUULLULUDLLLRRL", "--theta", "1e-12")
    assert d["V"][0] == pytest.approx(0.4079, abs=5e-5)
    d, _ = solve_json(capsys, "bellmanrl/FrozenLake-v0", "--gamma", "0.99", "--algo", "policy-iteration", "--policy",
                      "LUUULLULUDLLLRRL")
    assert d["changes"][0] == 2 and d["policy"] == [0, 3, 3, 3, 0, 0, 0, 0, 3, 1, 0, 0, 0, 2, 1, 0]  # Careful+
    assert d["V"][0] == pytest.approx(0.5420, abs=5e-5)


# ---------------------------------------------------------------------- five rooms
def test_five_rooms_q_table(capsys):
    assert example("five_rooms").main([]) == 0
    out = capsys.readouterr().out
    assert "q(1, 5) = 100 + 0.8 * max q(5, .) = 100" in out and "q(3, 1) = 0 + 0.8 * max q(1, .) = 80" in out
    assert out.count("  3        .   80.0   51.2      .   80.0      .") == 2  # learned and value iteration
    assert out.count("  4     64.0      .      .   64.0      .  100.0") == 2
    assert "-> match" in out
    d, L = solve_json(capsys, "bellmanrl/FiveRooms-v0")
    assert [d["V"][L[str(s)]] for s in range(5)] == pytest.approx([80, 100, 64, 80, 100])
    Q = np.array(d["Q"])
    assert Q[1, 5] == pytest.approx(100) and Q[3, 1] == pytest.approx(80) and Q[2, 3] == pytest.approx(64)


# ---------------------------------------------------------------------- shortest paths
def test_shortest_path_sweeps_are_bellman_ford(capsys):
    mod = example("shortest_path")
    assert mod.main([str(ROOT / "examples/models/shortest_path.toml")]) == 0
    out = capsys.readouterr().out
    assert "S -> B -> A -> C -> D -> T, cost 12" in out and "every value-iteration sweep equals a Bellman-Ford round" in out
    assert mod.main([str(ROOT / "examples/models/shortest_path_negative_cycle.toml")]) == 0
    out = capsys.readouterr().out
    assert "negative cycle: round 6" in out and "B, C" in out
    d, L = solve_json(capsys, "examples/models/shortest_path.toml")
    assert [d["V"][L[n]] for n in "SABCDT"] == [-12, -9, -10, -4, -2, 0]
    code, out = solve(capsys, "examples/models/shortest_path_negative_cycle.toml")
    assert code == 1 and "values keep growing" in out


# ---------------------------------------------------------------------- gamma = 1 says what it certified
def test_value_iteration_at_gamma_one_is_honest(capsys):
    code, out = solve(capsys, "bellmanrl/FrozenLake-v0", "--gamma", "1")
    assert code == 0
    assert "NOTE: gamma = 1: ||V_k+1 - V_k|| < epsilon gives no bound on ||V - V*||; certified instead" in out
    d, _ = solve_json(capsys, "bellmanrl/FrozenLake-v0", "--gamma", "1")
    assert 1e-5 < d["policy_gap"] < 1e-4  # the values are off by ~4e-5 at the default epsilon 1e-6
    assert "proper" in d["certified"] and d["error_bound"] > 1e300


# ---------------------------------------------------------------------- pymdptoolbox's forest through the CLI
def test_forest_finite_horizon_and_average_reward_cli(capsys):
    d, _ = solve_json(capsys, "examples/models/forest.toml", "--algo", "finite-horizon", "--horizon", "3")
    np.testing.assert_allclose(np.array(d["V"]).T, [[2.6973, 0.81, 0, 0], [5.9373, 3.24, 1, 0], [9.9373, 7.24, 4, 0]],
                               atol=1e-12)
    assert np.array(d["policy"]).T.tolist() == [[0, 0, 0], [0, 0, 1], [0, 0, 0]]
    for algo in ("relative-value-iteration", "average-policy-iteration"):
        d, _ = solve_json(capsys, "examples/models/forest.toml", "--algo", algo)
        assert d["gain"] == pytest.approx(3.24, abs=1e-9) and d["policy"] == [0, 0, 0] and len(d["bias"]) == 3
    d, _ = solve_json(capsys, "examples/models/forest.toml", "--algo", "linear-programming")
    np.testing.assert_allclose(d["V"], [26.244, 29.484, 33.484], atol=1e-9)
    assert np.sum(d["occupation"]) == pytest.approx(10.0)
    code, out = solve(capsys, "examples/models/forest.toml", "--algo", "finite-horizon")
    assert code == 2
