"""Solvers against published tables: the lecture's FrozenLake, Russell & Norvig 4x3, Sutton & Barto 4x4."""

import numpy as np
import pytest

from bellmanrl.envs import make_mdp
from bellmanrl.mdp import format_policy, parse_policy, uniform_random
from bellmanrl.planning import (
    evaluate_exact,
    evaluate_policy,
    modified_policy_iteration,
    policy_iteration,
    value_iteration,
)

SOLVERS = [value_iteration, policy_iteration, modified_policy_iteration]
LECTURE_POLICY = "LUUU L.L. UDL. .RD."  # Gymnasium order: 0 Left, 1 Down, 2 Right, 3 Up


@pytest.fixture(scope="module")
def frozen():
    return make_mdp("bellmanrl/FrozenLake-v0", map_name="4x4", is_slippery=True).with_gamma(1.0)


def test_lecture_frozenlake_evaluation_tables(frozen):
    policy = parse_policy(LECTURE_POLICY, frozen)
    assert policy[14] == 1 and policy[13] == 2  # down in 14, right in 13
    res = evaluate_policy(frozen, policy, theta=1e-10, method="synchronous", return_history=True)
    v = res.history
    assert np.all(v[0] == 0)
    assert v[1][14] == pytest.approx(1 / 3, abs=1e-12)
    assert v[2][14] == pytest.approx(4 / 9, abs=1e-12)
    assert v[2][13] == pytest.approx(1 / 9, abs=1e-12)
    # Only state 14 touches the goal in one step; after two, 10 and 13 see it too.
    assert np.count_nonzero(v[1]) == 1 and set(np.flatnonzero(v[2])) == {10, 13, 14}
    assert res.converged and res.residual < 1e-10
    np.testing.assert_allclose(res.V, evaluate_exact(frozen, policy), atol=1e-8)


def test_lecture_policy_is_the_optimal_frozenlake_policy(frozen):
    lecture = parse_policy(LECTURE_POLICY, frozen)
    free = ~frozen.terminal
    for solve in SOLVERS:
        res = solve(frozen)
        assert res.converged, res.stop_reason
        assert np.array_equal(res.policy[free], lecture[free]), format_policy(res.policy, frozen.action_labels)
    pi = policy_iteration(frozen)
    np.testing.assert_allclose(pi.V, evaluate_exact(frozen, lecture), atol=1e-12)
    assert pi.V[0] == pytest.approx(0.8235, abs=1e-4)


# Russell & Norvig, Figure 17.3: utilities of the 4x3 world, gamma = 1, living reward -0.04.
RN_TABLE = np.array([
    [0.812, 0.868, 0.918, 0.0],
    [0.762, np.nan, 0.660, 0.0],
    [0.705, 0.655, 0.611, 0.388],
])


@pytest.mark.parametrize("solve", SOLVERS, ids=lambda f: f.__name__)
def test_russell_norvig_utilities(solve):
    mdp = make_mdp("bellmanrl/RussellNorvig4x3-v0")
    assert mdp.gamma == 1.0
    res = solve(mdp)
    assert res.converged, res.stop_reason
    grid = mdp.layout.to_grid(res.V)
    np.testing.assert_allclose(grid, RN_TABLE, atol=5e-4, equal_nan=True)
    # Figure 17.3's policy: up, up, right... (the (3,1) cell goes left, the long way round).
    up, left, right = (mdp.action_labels.index(x) for x in ("up", "left", "right"))
    s11, s31 = mdp.layout.state_at(2, 0), mdp.layout.state_at(2, 2)
    assert res.policy[s11] == up and res.policy[s31] == left
    assert res.policy[mdp.layout.state_at(0, 2)] == right


SUTTON_RANDOM = np.array([[0, -14, -20, -22], [-14, -18, -20, -20], [-20, -20, -18, -14], [-22, -20, -14, 0]], float)
# Figure 4.1, k = 1, 2, 3 (the book prints one decimal; these are the exact values).
SUTTON_K = {
    1: np.array([[0, -1, -1, -1], [-1, -1, -1, -1], [-1, -1, -1, -1], [-1, -1, -1, 0]], float),
    2: np.array([[0, -1.75, -2, -2], [-1.75, -2, -2, -2], [-2, -2, -2, -1.75], [-2, -2, -1.75, 0]]),
    3: np.array([[0, -2.4375, -2.9375, -3], [-2.4375, -2.875, -3, -2.9375],
                 [-2.9375, -3, -2.875, -2.4375], [-3, -2.9375, -2.4375, 0]]),
}
SUTTON_K3_BOOK = np.array([[0, -2.4, -2.9, -3.0], [-2.4, -2.9, -3.0, -2.9], [-2.9, -3.0, -2.9, -2.4], [-3.0, -2.9, -2.4, 0]])


@pytest.mark.parametrize("method", ["synchronous", "in-place"])
def test_sutton_barto_random_policy(method):
    mdp = make_mdp("bellmanrl/SuttonGrid4x4-v0")
    res = evaluate_policy(mdp, uniform_random(16, 4), theta=1e-9, method=method, return_history=True)
    assert res.converged
    np.testing.assert_allclose(res.V.reshape(4, 4), SUTTON_RANDOM, atol=1e-6)
    if method == "synchronous":
        for k, table in SUTTON_K.items():
            np.testing.assert_allclose(res.history[k].reshape(4, 4), table, atol=1e-12)
        np.testing.assert_allclose(res.history[3].reshape(4, 4), SUTTON_K3_BOOK, atol=0.05)
    else:
        sync = evaluate_policy(mdp, uniform_random(16, 4), theta=1e-9)
        assert res.iterations < sync.iterations  # Gauss-Seidel needs fewer sweeps
    np.testing.assert_allclose(evaluate_exact(mdp, uniform_random(16, 4)).reshape(4, 4), SUTTON_RANDOM, atol=1e-9)


@pytest.mark.parametrize("solve", SOLVERS, ids=lambda f: f.__name__)
def test_sutton_barto_optimal_values(solve):
    mdp = make_mdp("bellmanrl/SuttonGrid4x4-v0")
    res = solve(mdp)
    steps = np.array([[0, 1, 2, 3], [1, 2, 3, 2], [2, 3, 2, 1], [3, 2, 1, 0]], float)
    assert res.converged
    np.testing.assert_allclose(res.V.reshape(4, 4), -steps, atol=1e-9)
