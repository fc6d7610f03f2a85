"""Grid worlds: published values (Russell & Norvig, Sutton & Barto), noise, bumps, walls, rendering."""

import numpy as np
import pytest

from bellmanrl.envs import make, make_mdp
from bellmanrl.errors import ConfigError
from bellmanrl.mdp import uniform_random


def optimal_values(mdp, sweeps=3000):
    V = np.zeros(mdp.n_states)
    for _ in range(sweeps):
        V = mdp.bellman_optimality(V)
    return V


def exact_values(mdp, policy):
    P, r = mdp.policy_model(policy)
    return np.linalg.solve(np.eye(mdp.n_states) - mdp.gamma * P.toarray(), r)


def test_russell_norvig_utilities():
    """AIMA Fig. 17.3: 0.812 0.868 0.918 / 0.762 # 0.660 / 0.705 0.655 0.611 0.388 (gamma = 1)."""
    m = make_mdp("bellmanrl/RussellNorvig4x3-v0")
    assert m.gamma == 1.0 and m.n_states == 11
    grid = m.layout.to_grid(optimal_values(m))
    expected = np.array([[0.812, 0.868, 0.918, 0.0], [0.762, np.nan, 0.660, 0.0], [0.705, 0.655, 0.611, 0.388]])
    np.testing.assert_allclose(grid, expected, atol=5e-4)
    assert m.initial.argmax() == m.state_labels.index("(1,1)") and m.initial.max() == 1.0


def test_russell_norvig_noise_and_living_reward_by_hand():
    m = make_mdp("bellmanrl/RussellNorvig4x3-v0")
    P, R = m.P_dense(), m.R_dense()
    s = m.layout.state_at(0, 2)  # (3,3), left of +1
    right, up = 2, 3
    plus, below = m.layout.state_at(0, 3), m.layout.state_at(1, 2)
    assert P[s, right, plus] == pytest.approx(0.8)
    assert P[s, right, s] == pytest.approx(0.1)  # slips up into the edge: stays
    assert P[s, right, below] == pytest.approx(0.1)
    assert R[s, right, plus] == pytest.approx(1 - 0.04) and R[s, right, s] == pytest.approx(-0.04)
    # next to the solid cell: (2,3) moving down bumps into it with 0.8
    s = m.layout.state_at(0, 1)
    assert P[s, 1, s] == pytest.approx(0.8)
    assert P[s, up, s] == pytest.approx(0.8)  # up bumps into the top edge


def test_sutton_grid_random_policy_values():
    """Sutton & Barto Fig. 4.1, k = infinity: 0 -14 -20 -22 / -14 -18 -20 -20 / ..."""
    m = make_mdp("bellmanrl/SuttonGrid4x4-v0")
    v = exact_values(m, uniform_random(16, 4))
    expected = [0, -14, -20, -22, -14, -18, -20, -20, -20, -20, -18, -14, -22, -20, -14, 0]
    np.testing.assert_allclose(v, expected, atol=1e-9)
    assert m.terminal.nonzero()[0].tolist() == [0, 15]
    assert np.allclose(m.initial[1:15], 1 / 14)


def test_robot_grid_defaults_and_walls():
    m = make_mdp("bellmanrl/RobotGrid3x3-v0", goal="L7")  # the default is L9 (the notes)
    assert m.state_labels == tuple(f"L{i}" for i in range(1, 10)) and m.gamma == 0.9
    L = {lab: i for i, lab in enumerate(m.state_labels)}
    P = m.P_dense()
    down, right = 1, 2
    assert P[L["L1"], down, L["L1"]] == 1.0  # wall L1|L4
    assert P[L["L2"], down, L["L5"]] == 1.0
    assert P[L["L5"], right, L["L5"]] == 1.0  # wall L5|L6
    V = optimal_values(m, 200).round(6)
    assert V[L["L7"]] == 0.0 and m.terminal[L["L7"]]
    assert V[L["L4"]] == 1.0 and V[L["L8"]] == 1.0
    assert V[L["L5"]] == 0.9 and V[L["L9"]] == 0.9
    assert V[L["L2"]] == pytest.approx(0.81) and V[L["L1"]] == pytest.approx(0.729)
    assert V[L["L6"]] == pytest.approx(0.9 ** 4)  # L6 -> L3 -> L2 -> L5 -> L8 -> L7
    # configurable: no walls, goal L9
    m2 = make_mdp("bellmanrl/RobotGrid3x3-v0", walls=[], goal="L9", start="L1")
    assert optimal_values(m2, 100)[0] == pytest.approx(0.9 ** 3) and m2.initial[0] == 1.0
    assert make_mdp("bellmanrl/RobotGrid3x3-v0", walls="L1-L2").P_dense()[0, right, 0] == 1.0
    with pytest.raises(ConfigError, match="adjacent"):
        make_mdp("bellmanrl/RobotGrid3x3-v0", walls=["L1-L9"])


def test_general_gridworld():
    m = make_mdp("bellmanrl/GridWorld-v0", grid="S.#/..G", rewards={"G": 5}, living_reward=-1, success_prob=0.6)
    assert m.n_states == 5
    P = m.P_dense()
    s0 = 0  # top left; right moves to state 1 with 0.6, up/down slips 0.2 each
    assert P[s0, 2, 1] == pytest.approx(0.6) and P[s0, 2, 0] == pytest.approx(0.2)
    assert P[s0, 2, m.layout.state_at(1, 0)] == pytest.approx(0.2)
    assert P[1, 2, 1] == pytest.approx(0.6 + 0.2)  # right into the solid cell and up off the edge bump
    g = m.layout.state_at(1, 2)
    assert m.R_dense()[m.layout.state_at(1, 1), 2, g] == pytest.approx(5 - 1)
    with pytest.raises(ConfigError, match="cell"):
        make_mdp("bellmanrl/GridWorld-v0", grid=["S.?"])
    with pytest.raises(ConfigError, match="success_prob"):
        make_mdp("bellmanrl/GridWorld-v0", success_prob=1.5)


def test_gridworld_env_samples_match_slip_noise():
    env = make("bellmanrl/RussellNorvig4x3-v0").unwrapped
    env.reset(seed=1)
    start = env.s
    counts = {}
    n = 5000
    for _ in range(n):
        env.s = start
        s2, r, *_ = env.step(3)  # up from (1,1): up 0.8, left bumps 0.1, right 0.1
        counts[s2] = counts.get(s2, 0) + 1
        assert r == pytest.approx(-0.04)
    P = env.mdp.P_dense()[start, 3]
    for s2, c in counts.items():
        assert abs(c / n - P[s2]) < 4 * np.sqrt(P[s2] * (1 - P[s2]) / n)


@pytest.mark.parametrize("env_id", ["bellmanrl/RussellNorvig4x3-v0", "bellmanrl/SuttonGrid4x4-v0",
                                    "bellmanrl/RobotGrid3x3-v0", "bellmanrl/GridWorld-v0"])
def test_grid_render_text_and_rgb(env_id):
    env = make(env_id, render_mode="ansi")
    env.reset(seed=0)
    rows = env.unwrapped.mdp.layout.rows
    assert env.render().count("\n") == rows
    env = make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    lay = env.unwrapped.mdp.layout
    assert img.shape == (lay.rows * 32, lay.cols * 32, 3)
    assert (img == np.array([220, 30, 30], dtype=np.uint8)).all(axis=2).sum() > 20  # the agent


def test_robot_walls_drawn():
    env = make("bellmanrl/RobotGrid3x3-v0", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert (img[32, 0:32] == 0).all()  # the wall L1|L4 along the top edge of L4
