"""Finite horizon, average reward and linear programming against pymdptoolbox's documented examples.

The golden numbers are those of pymdptoolbox's docstrings (sawcordwell/pymdptoolbox,
``src/mdptoolbox/mdp.py``), on its ``mdptoolbox.example.forest()`` problem with the defaults
S=3, r1=4, r2=2, p=0.1, which we build here in pymdptoolbox's own layout (pymdptoolbox is not
a dependency):

    P[0] (wait) = [[p, 1-p, 0], [p, 0, 1-p], [p, 0, 1-p]],   P[1] (cut) = [[1, 0, 0]] * 3,
    R[:, 0] = [0, 0, r1],   R[:, 1] = [0, 1, r2].
"""

from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp

from bellmanrl.errors import ConfigError, MultichainError, ShapeError
from bellmanrl.mdp import TabularMDP
from bellmanrl.mdp.io import load_model
from bellmanrl.planning import (
    average_policy_iteration,
    finite_horizon,
    linear_programming,
    policy_iteration,
    relative_value_iteration,
    value_iteration,
)
from bellmanrl.planning.random_models import random_sparse_mdp


def forest(S=3, r1=4.0, r2=2.0, p=0.1):
    """mdptoolbox.example.forest() in pymdptoolbox's layout: P (A, S, S), R (S, A)."""
    P = np.zeros((2, S, S))
    P[0, :, 0] = p
    for s in range(S):
        P[0, s, min(s + 1, S - 1)] = 1 - p
    P[1, :, 0] = 1.0
    R = np.zeros((S, 2))
    R[S - 1, 0] = r1
    R[1:, 1] = 1.0
    R[S - 1, 1] = r2
    return P, R


#: pymdptoolbox's second documented example (ValueIteration and RelativeValueIteration docstrings).
P2 = np.array([[[0.5, 0.5], [0.8, 0.2]], [[0, 1], [0.1, 0.9]]])
R2 = np.array([[5, 10], [-1, 2]])


# ---------------------------------------------------------------------- finite horizon
def test_finite_horizon_is_pymdptoolbox_docstring_on_forest():
    """FiniteHorizon(P, R, 0.9, 3): fh.V and fh.policy of the docstring (its V[:, n] is our stage n)."""
    res = finite_horizon(TabularMDP.from_pymdptoolbox(*forest(), 0.9), 3)
    expected_V = np.array([[2.6973, 0.81, 0.0, 0.0], [5.9373, 3.24, 1.0, 0.0], [9.9373, 7.24, 4.0, 0.0]])
    np.testing.assert_allclose(res.stage_values.T, expected_V, atol=1e-12)
    np.testing.assert_array_equal(res.stage_policies.T, [[0, 0, 0], [0, 0, 1], [0, 0, 0]])
    assert res.converged and res.iterations == 3 and res.residual == 0.0
    np.testing.assert_allclose(res.V, expected_V[:, 0], atol=1e-12)
    d = res.to_dict()
    assert np.shape(d["V"]) == (4, 3) and np.shape(d["policy"]) == (3, 3)


def test_finite_horizon_model_file_and_terminal_reward():
    mdp = load_model("examples/models/forest.toml")
    res = finite_horizon(mdp, 3)
    np.testing.assert_allclose(res.stage_values[0], [2.6973, 5.9373, 9.9373], atol=1e-12)
    # h: one more stage by hand from the stage-0 values of the 3-stage problem = the 4-stage problem
    four = finite_horizon(mdp, 4)
    res_h = finite_horizon(mdp, 1, h=res.stage_values[0])
    np.testing.assert_allclose(res_h.V, four.V, atol=1e-12)
    # one stage with h = (10, 0, 0): wait is worth r + 0.9 * 0.1 * 10, cut r + 0.9 * 10
    h = np.array([10.0, 0.0, 0.0])
    one = finite_horizon(mdp, 1, h=h)
    np.testing.assert_allclose(one.V, [max(0.9, 9.0), max(0.9, 1 + 9.0), max(4 + 0.9, 2 + 9.0)], atol=1e-12)
    np.testing.assert_array_equal(one.policy, [1, 1, 1])
    one = finite_horizon(mdp, 1, h=[0.0, 0.0, 5.0])  # waiting into "old" earns 0.9 * 0.9 * 5 = 4.05 > cut's 1
    np.testing.assert_allclose(one.V, [0.0, 0.9 * 0.9 * 5, 4 + 0.9 * 0.9 * 5], atol=1e-12)
    np.testing.assert_array_equal(one.policy, [0, 0, 0])
    with pytest.raises(ConfigError, match="horizon"):
        finite_horizon(mdp, 0)
    with pytest.raises(ConfigError, match="one per state"):
        finite_horizon(mdp, 2, h=[1.0])


def test_finite_horizon_long_horizon_tends_to_the_discounted_optimum():
    mdp = TabularMDP.from_pymdptoolbox(*forest(), 0.9)
    pi = policy_iteration(mdp)
    np.testing.assert_allclose(finite_horizon(mdp, 400).V, pi.V, atol=1e-12)
    # pymdptoolbox's PolicyIteration docstring on the forest problem
    np.testing.assert_allclose(pi.V, [26.244, 29.484, 33.484], atol=1e-9)


# ---------------------------------------------------------------------- average reward
def test_rvi_is_pymdptoolbox_docstring_on_forest():
    """RelativeValueIteration(P, R): average_reward 3.2399999999999993, policy (0, 0, 0), iter 4.

    pymdptoolbox's average_reward is the lower end of our certified bracket, after the same
    number of Bellman backups (its stopping rule is ours: span(T h - h) < epsilon, 0.01 there).
    The exact gain is 3.24: stationary distribution (0.1, 0.09, 0.81) of "always wait", times
    the reward 4 of the oldest state. (An older docstring printed 2.43.)
    """
    res = relative_value_iteration(TabularMDP.from_pymdptoolbox(*forest(), 0.9), epsilon=0.01)
    assert res.extra["gain_lower"] == pytest.approx(3.2399999999999993, abs=1e-12)
    assert res.iterations == 4 and res.converged
    np.testing.assert_array_equal(res.policy, [0, 0, 0])
    assert res.gain == pytest.approx(0.81 * 4, abs=1e-12)
    assert res.extra["gain_of_policy"] == pytest.approx(3.24, abs=1e-12)


def test_rvi_is_pymdptoolbox_docstring_on_two_states():
    """average_reward 3.8852352464118312, policy (1, 0), iter 29; the exact gain is 35/9.

    Policy (1, 0) cycles 0 -> 1 (reward 10) and 1 -> 0 w.p. 0.8 (reward -1): stationary
    (4/9, 5/9), gain 40/9 - 5/9 = 35/9.
    """
    mdp = TabularMDP.from_pymdptoolbox(P2, R2, 0.9)
    loose = relative_value_iteration(mdp, epsilon=0.01)
    assert loose.extra["gain_lower"] == pytest.approx(3.8852352464118312, abs=1e-12)
    assert loose.iterations == 29
    np.testing.assert_array_equal(loose.policy, [1, 0])
    tight = relative_value_iteration(mdp)
    assert tight.converged and tight.residual < 1e-8
    assert tight.extra["gain_lower"] <= 35 / 9 <= tight.extra["gain_upper"]
    assert tight.gain == pytest.approx(35 / 9, abs=1e-8)


@pytest.mark.parametrize("solver", [relative_value_iteration, average_policy_iteration])
def test_average_reward_optimality_equation_and_bias(solver):
    mdp = TabularMDP.from_pymdptoolbox(P2, R2, 0.9)
    res = solver(mdp)
    g, h = res.gain, res.bias
    # g + h(s) = max_a [r(s, a) + sum_s' P(s'|s,a) h(s')]
    lhs = g + h
    rhs = (mdp.r_sa + np.einsum("sat,t->sa", mdp.P_dense(), h)).max(axis=1)
    np.testing.assert_allclose(lhs, rhs, atol=1e-8)
    # bias weighted to zero by the stationary distribution (4/9, 5/9) of the optimal policy
    assert 4 / 9 * h[0] + 5 / 9 * h[1] == pytest.approx(0.0, abs=1e-9)
    assert h[0] - h[1] == pytest.approx(10 - g, abs=1e-8)  # from state 0: 10 now, then state 1
    assert res.to_dict()["gain"] == pytest.approx(35 / 9, abs=1e-8)


def test_average_policy_iteration_is_exact_on_forest():
    res = average_policy_iteration(TabularMDP.from_pymdptoolbox(*forest(), 0.9))
    assert res.converged and res.gain == pytest.approx(3.24, abs=1e-13)
    np.testing.assert_array_equal(res.policy, [0, 0, 0])


def test_periodic_chain_needs_the_aperiodicity_transform():
    """One action, 0 <-> 1 with rewards 1 and 0: gain 1/2; plain RVI oscillates, tau = 0.5 converges."""
    P = np.array([[[0.0, 1.0]], [[1.0, 0.0]]])
    mdp = TabularMDP(P, np.array([[1.0], [0.0]]), 1.0)
    plain = relative_value_iteration(mdp, max_iter=200)
    assert not plain.converged and "tau" in plain.stop_reason
    lazy = relative_value_iteration(mdp, tau=0.5)
    assert lazy.converged and lazy.gain == pytest.approx(0.5, abs=1e-8)
    np.testing.assert_allclose(lazy.bias, [0.25, -0.25], atol=1e-8)


def test_multichain_models_are_refused():
    # two absorbing states that no action leaves: no policy is unichain
    P = np.zeros((3, 1, 3))
    P[0, 0, [1, 2]] = 0.5
    P[1, 0, 1] = P[2, 0, 2] = 1.0
    two_traps = TabularMDP(P, np.array([[0.0], [1.0], [0.0]]), 1.0)
    for solver in (relative_value_iteration, average_policy_iteration):
        with pytest.raises(MultichainError, match="multichain: 2 closed classes"):
            solver(two_traps)
    # unichain under some policies only: "stay" in both states splits the chain
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[1, 0, 1] = 1.0  # stay
    P[0, 1, 1] = P[1, 1, 0] = 1.0  # switch
    mixed = TabularMDP(P, np.array([[1.0, 0.0], [2.0, 0.0]]), 1.0)
    with pytest.raises(MultichainError, match="2 recurrent classes"):
        average_policy_iteration(mixed, policy0=np.array([0, 0]))


# ---------------------------------------------------------------------- linear programming
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_lp_equals_value_iteration_on_random_models(seed):
    mdp = random_sparse_mdp(60, n_actions=3, n_successors=4, gamma=0.9, seed=seed)
    lp = linear_programming(mdp)
    vi = value_iteration(mdp, epsilon=1e-12)
    assert lp.converged
    np.testing.assert_allclose(lp.V, vi.V, atol=1e-8, rtol=0)
    np.testing.assert_array_equal(lp.policy, vi.policy)


def test_lp_dual_is_the_occupation_measure():
    mdp = random_sparse_mdp(40, n_actions=3, n_successors=3, gamma=0.8, seed=5)
    lp = linear_programming(mdp)
    x = np.asarray(lp.extra["occupation"])
    assert lp.extra["weights"] == "initial distribution"
    # total mass 1 / (1 - gamma); flow: sum_a x(s', a) - gamma sum P(s'|s,a) x(s, a) = alpha(s')
    assert x.sum() == pytest.approx(1 / (1 - mdp.gamma), rel=1e-9)
    inflow = np.einsum("sa,sat->t", x, mdp.P_dense())
    np.testing.assert_allclose(x.sum(axis=1) - mdp.gamma * inflow, mdp.initial, atol=1e-9)
    # it is the discounted visitation of the optimal policy: d = alpha (I - gamma P_pi)^-1
    pi = lp.policy
    P_pi = mdp.P_dense()[np.arange(mdp.n_states), pi]
    d = np.linalg.solve((np.eye(mdp.n_states) - mdp.gamma * P_pi).T, mdp.initial)
    np.testing.assert_allclose(x[np.arange(mdp.n_states), pi], d, atol=1e-9)
    # strong duality: r . x = alpha . V
    assert float((mdp.r_sa * x).sum()) == pytest.approx(float(mdp.initial @ lp.V), rel=1e-9)


def test_lp_terminal_states_and_gamma_one():
    mdp = load_model("examples/models/forest.toml")
    np.testing.assert_allclose(linear_programming(mdp).V, [26.244, 29.484, 33.484], atol=1e-9)
    with pytest.raises(ConfigError, match="gamma < 1"):
        linear_programming(mdp.with_gamma(1.0))
    from bellmanrl.envs import make_mdp

    lake = make_mdp("bellmanrl/FrozenLake-v0", gamma=0.99)
    np.testing.assert_allclose(linear_programming(lake).V, value_iteration(lake, epsilon=1e-12).V, atol=1e-9)


# ---------------------------------------------------------------------- pymdptoolbox's reward forms
def expected_r_sa(P, R_per_action_matrix):
    """r(s, a) = sum_s' P[a][s, s'] R[a][s, s'] as pymdptoolbox computes it."""
    return np.stack([(np.asarray(P[a]) * np.asarray(R_per_action_matrix[a])).sum(axis=1) for a in range(len(P))], axis=1)


def test_from_pymdptoolbox_accepts_every_reward_form():
    P, R = forest()
    base = TabularMDP.from_pymdptoolbox(P, R, 0.9)
    np.testing.assert_array_equal(base.r_sa, R)
    Rmat = np.stack([np.tile(R[:, a][:, None], (1, 3)) for a in range(2)])  # (A, S, S), R(s, a) on every s'
    forms = {
        "(A, S, S) array": Rmat,
        "list of sparse (S, S)": [sp.csr_matrix(m) for m in Rmat],
        "object array of (S, S)": np.array([Rmat[0], Rmat[1]] + [None], dtype=object)[:2],
        "list of (S, 1) columns": [R[:, a].reshape(3, 1) for a in range(2)],
        "tuple of sparse columns": tuple(sp.csr_matrix(R[:, a].reshape(3, 1)) for a in range(2)),
    }
    for name, Rf in forms.items():
        m = TabularMDP.from_pymdptoolbox(P, Rf, 0.9)
        np.testing.assert_allclose(m.r_sa, R, atol=0, err_msg=name)
    # sparse P given per action, and a per-action (S,) row, which pymdptoolbox broadcasts onto s'
    Ps = [sp.csr_matrix(P[a]) for a in range(2)]
    rows = [np.array([1.0, 2.0, 3.0]), np.array([0.0, 5.0, 0.0])]
    m = TabularMDP.from_pymdptoolbox(Ps, rows, 0.9)
    np.testing.assert_allclose(m.r_sa, expected_r_sa(P, [np.tile(r, (3, 1)) for r in rows]), atol=1e-15)
    # a plain (S,) reward vector
    np.testing.assert_allclose(TabularMDP.from_pymdptoolbox(P, [1.0, 2.0, 3.0], 0.9).r_sa, [[1, 1], [2, 2], [3, 3]])
    # sparse, irregular R[a][s, s'] that differs by successor
    Rsp = [sp.csr_matrix(np.arange(9.0).reshape(3, 3)), sp.csr_matrix(-np.ones((3, 3)))]
    m = TabularMDP.from_pymdptoolbox(Ps, Rsp, 0.9)
    np.testing.assert_allclose(m.r_sa, expected_r_sa(P, [r.toarray() for r in Rsp]), atol=1e-15)
    with pytest.raises(ShapeError, match=r"R\[1\] has shape"):
        TabularMDP.from_pymdptoolbox(P, [np.zeros((3, 3)), np.zeros((2, 2))], 0.9)


def test_rationals_of_the_forest_gain():
    """The 3.24 above as a fraction: pi = (1/10, 9/100, 81/100), gain = 81/100 * 4."""
    p = Fraction(1, 10)
    pi0 = p
    pi1 = (1 - p) * pi0
    pi2 = 1 - pi0 - pi1
    assert pi2 * 4 == Fraction(324, 100)
    res = average_policy_iteration(TabularMDP.from_pymdptoolbox(*forest(), 0.9))
    assert res.gain == pytest.approx(float(pi2 * 4), abs=1e-14)


def test_average_reward_counts_transitions_into_terminal_states():
    """0 -> 1 -> 2 (terminal, absorbing): one recurrent class {2}, gain 0, bias = reward still to come."""
    P = np.zeros((3, 1, 3))
    P[0, 0, 1] = P[1, 0, 2] = P[2, 0, 2] = 1.0
    R = np.zeros((3, 1, 3))
    R[0, 0, 1], R[1, 0, 2] = 3.0, 5.0
    mdp = TabularMDP(P, R, 1.0, terminal=[2])
    for solver in (relative_value_iteration, average_policy_iteration):
        res = solver(mdp)
        assert res.converged and res.gain == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(res.bias, [8.0, 5.0, 0.0], atol=1e-12)


def test_average_policy_iteration_gains_improve():
    """From the worst start (0, 1), gain 2.5, policy iteration climbs to 35/9 (hand values in the RVI test)."""
    res = average_policy_iteration(TabularMDP.from_pymdptoolbox(P2, R2, 0.9), policy0=np.array([0, 1]))
    gains = res.extra["gains"]
    assert gains[0] == pytest.approx(2.5) and gains[-1] == pytest.approx(35 / 9)
    assert all(b >= a - 1e-12 for a, b in zip(gains, gains[1:]))
    assert res.residuals[-1] < 1e-12 and len(res.residuals) == len(gains)
