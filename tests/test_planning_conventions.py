"""The utility convention (terminal_values): model, files, environments and every solver agree."""

import numpy as np
import pytest

from bellmanrl.envs import make, make_mdp
from bellmanrl.errors import ModelFileError, ShapeError, TerminalRewardError
from bellmanrl.mdp import TabularMDP
from bellmanrl.mdp.io import load_model, save_model
from bellmanrl.planning import (
    evaluate_policy,
    finite_horizon,
    linear_programming,
    modified_policy_iteration,
    policy_iteration,
    value_iteration,
)


def corridor(gamma=0.5, **kw):
    """0 -> 1 -> 2 (terminal, utility 8): move pays -1; by hand V(1) = -1 + gamma 8, V(0) = -1 + gamma V(1)."""
    P = np.zeros((3, 1, 3))
    P[0, 0, 1] = P[1, 0, 2] = P[2, 0, 2] = 1.0
    R = np.array([[-1.0], [-1.0], [0.0]])
    return TabularMDP(P, R, gamma, terminal=[2], terminal_values={2: 8.0}, **kw)


def test_utility_convention_by_hand_for_every_solver():
    m = corridor()
    v1 = -1 + 0.5 * 8
    expected = [-1 + 0.5 * v1, v1, 8.0]
    for res in (value_iteration(m, epsilon=1e-12), policy_iteration(m), modified_policy_iteration(m, epsilon=1e-12),
                linear_programming(m), evaluate_policy(m, np.zeros(3, dtype=int), theta=1e-12),
                finite_horizon(m, 5)):
        np.testing.assert_allclose(res.V, expected, atol=1e-10, err_msg=res.algo)
        np.testing.assert_allclose(res.Q[2], [8.0], err_msg=res.algo)
    # two-stage horizon: state 0 cannot reach the terminal in time, so only its step cost counts
    np.testing.assert_allclose(finite_horizon(m, 1).V, [-1.0, v1, 8.0])


def test_rewards_are_folded_and_refolded_with_gamma():
    m = corridor(gamma=0.5)
    assert m.r_sa[1, 0] == pytest.approx(-1 + 0.5 * 8)
    m9 = m.with_gamma(0.9)
    assert m9.r_sa[1, 0] == pytest.approx(-1 + 0.9 * 8) and m.r_sa[1, 0] == pytest.approx(3.0)
    np.testing.assert_allclose(value_iteration(m9, epsilon=1e-12).V[:2], [-1 + 0.9 * (-1 + 0.9 * 8), -1 + 0.9 * 8])
    np.testing.assert_allclose(m.first_backup(), [-1.0, -1.0, 8.0])  # Russell & Norvig's U_1
    rows = list(m.transitions())
    assert (1, 0, 2, 1.0, -1.0) in rows  # files and transitions() keep the unfolded reward


def test_terminal_values_validation():
    P = np.zeros((2, 1, 2))
    P[:, 0, 1] = 1.0
    with pytest.raises(TerminalRewardError, match="not terminal"):
        TabularMDP(P, np.zeros(2), 0.9, terminal=[1], terminal_values=[5.0, 1.0])
    with pytest.raises(ShapeError, match="one per state"):
        TabularMDP(P, np.zeros(2), 0.9, terminal=[1], terminal_values=[1.0])


@pytest.mark.parametrize("suffix", [".toml", ".json", ".npz"])
def test_model_files_round_trip_terminal_values(tmp_path, suffix):
    m = make_mdp("bellmanrl/RussellNorvig4x3-v0", living_reward=0.0, gamma=0.9, terminal_utilities=True)
    path = save_model(m, tmp_path / f"rn{suffix}")
    back = load_model(path)
    np.testing.assert_array_equal(back.terminal_values, m.terminal_values)
    np.testing.assert_allclose(back.r_sa, m.r_sa)
    np.testing.assert_allclose(value_iteration(back, epsilon=1e-12).V, value_iteration(m, epsilon=1e-12).V)


def test_model_file_terminal_values_errors(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('gamma = 0.9\nstates = ["a", "b"]\nactions = 1\nterminal = ["b"]\nterminal_values = { a = 1.0 }\n'
                 'transitions = [["a", 0, "b", 1.0]]\n')
    with pytest.raises(ModelFileError, match="terminal_values: state 'a' is not listed in 'terminal'"):
        load_model(f)
    f.write_text('gamma = 0.9\nstates = ["a", "b"]\nactions = 1\nterminal = ["b"]\nterminal_values = [2.5]\n'
                 'transitions = [["a", 0, "b", 1.0]]\n')
    assert load_model(f).terminal_values.tolist() == [0.0, 2.5]


def test_environment_samples_the_folded_reward():
    """Planning and simulation agree: the env pays gamma U on entering a terminal, so returns match V."""
    env = make("bellmanrl/RussellNorvig4x3-v0", living_reward=0.0, gamma=0.9, terminal_utilities=True)
    mdp = env.unwrapped.mdp
    s, _ = env.reset(seed=0)
    L = {lab: i for i, lab in enumerate(mdp.state_labels)}
    env.unwrapped.s = L["(3,3)"]
    rewards = set()
    for seed in range(40):
        env.unwrapped.s = L["(3,3)"]
        _, r, term, _, _ = env.step(2)  # right, into +1 with probability 0.8
        if term:
            rewards.add(round(r, 12))
        env.reset(seed=seed)
    assert rewards == {0.9}
    env.close()
