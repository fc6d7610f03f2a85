"""The TabularMDP: construction, Bellman backups on hand numbers, one test per validation error."""

import numpy as np
import pytest
import scipy.sparse as sp

from bellmanrl.errors import (
    DiscountError,
    ProbabilityError,
    RewardError,
    ShapeError,
    StochasticError,
    TerminalRewardError,
)
from bellmanrl.mdp import TabularMDP, epsilon_greedy, greedy, parse_policy, policy_matrix


def two_state():
    """s0 --a0--> s0 (r=1); s0 --a1--> s1 terminal (r=5) w.p. 0.5, stays w.p. 0.5 (r=0)."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0
    P[0, 1, 1] = 0.5
    P[0, 1, 0] = 0.5
    P[1, :, 1] = 1.0
    R = np.zeros((2, 2, 2))
    R[0, 0, 0] = 1.0
    R[0, 1, 1] = 5.0
    return TabularMDP(P, R, 0.9, terminal=[1], state_labels=["start", "end"])


def test_expected_reward_and_backups_by_hand():
    m = two_state()
    assert m.r_sa[0].tolist() == [1.0, 2.5]
    assert m.r_sa[1].tolist() == [0.0, 0.0]
    V = np.array([10.0, 99.0])  # the terminal's value is ignored: V(terminal) = 0
    Q = m.q_from_v(V)
    assert Q[0, 0] == pytest.approx(1 + 0.9 * 10)
    assert Q[0, 1] == pytest.approx(2.5 + 0.9 * 0.5 * 10)
    assert Q[1].tolist() == [0.0, 0.0]
    assert m.bellman_optimality(V)[0] == pytest.approx(10.0)
    assert m.bellman_expectation(V, np.array([1, 0]))[0] == pytest.approx(7.0)
    assert m.bellman_expectation(V, np.full((2, 2), 0.5))[0] == pytest.approx(0.5 * 10 + 0.5 * 7)


def test_policy_model_solves_to_hand_value():
    m = two_state()
    P_pi, r_pi = m.policy_model(np.array([1, 0]))
    v = np.linalg.solve(np.eye(2) - 0.9 * P_pi.toarray(), r_pi)
    # v0 = 2.5 + 0.9 * 0.5 * v0  =>  v0 = 2.5 / 0.55
    assert v[0] == pytest.approx(2.5 / 0.55)
    assert v[1] == 0.0


def test_bellman_csr_drops_terminal_rows_and_columns():
    m = two_state()
    P = m.bellman_csr().toarray()
    # row s*A + a; the terminal state's rows and the column leading into it are gone
    assert P.tolist() == [[1.0, 0.0], [0.5, 0.0], [0.0, 0.0], [0.0, 0.0]]
    arr = m.bellman_arrays()
    assert arr is m.bellman_arrays() and arr is m.with_gamma(0.5).bellman_arrays()  # cached, shared
    assert arr.indptr.dtype == np.int64 and arr.indices.dtype == np.int32
    assert arr.indptr.tolist() == [0, 1, 2, 2, 2] and arr.data.tolist() == [1.0, 0.5]
    assert arr.reward.tolist() == m.r_sa.ravel().tolist() == [1.0, 2.5, 0.0, 0.0]
    assert (arr.n_states, arr.n_actions) == (2, 2)


def test_reward_forms_agree():
    m3 = two_state()
    R_sa = m3.r_sa.copy()
    m2 = TabularMDP(m3.P_dense(), R_sa, 0.9, terminal=[1])
    assert np.allclose(m2.r_sa, m3.r_sa)
    m1 = TabularMDP(m3.P_dense(), np.array([2.0, 0.0]), 0.9, terminal=[1])
    assert m1.r_sa[0].tolist() == [2.0, 2.0]


def test_sparse_and_dense_give_same_operators():
    rng = np.random.default_rng(0)
    S, A = 30, 3
    P = rng.random((S, A, S)) * (rng.random((S, A, S)) < 0.2)
    P[:, :, 0] += 1e-3
    P /= P.sum(axis=2, keepdims=True)
    R = rng.normal(size=(S, A))
    dense = TabularMDP(P, R, 0.95, sparse=False)
    sparse = TabularMDP(sp.csr_matrix(P.reshape(S * A, S)), R, 0.95)
    assert not dense.is_sparse and sparse.is_sparse
    V = rng.normal(size=S)
    assert np.allclose(dense.q_from_v(V), sparse.q_from_v(V))
    assert np.allclose(sparse.P_dense(), P)


def test_sampling_follows_model():
    m = two_state()
    rng = np.random.default_rng(1)
    draws = [m.sample_step(0, 1, rng) for _ in range(4000)]
    frac_end = np.mean([s2 == 1 for s2, _ in draws])
    assert abs(frac_end - 0.5) < 0.04
    assert all(r == (5.0 if s2 == 1 else 0.0) for s2, r in draws)
    assert m.sample_initial(rng) == 0  # uniform over non-terminal states


def test_from_gymnasium_table():
    table = {0: {0: [(1.0, 1, 1.0, True)]}, 1: {0: [(1.0, 1, 0.0, True)]}}
    m = TabularMDP.from_gymnasium(table, 2, 1, 1.0)
    assert m.terminal.tolist() == [False, True]
    assert m.r_sa[0, 0] == 1.0


@pytest.mark.parametrize(
    "mutate, exc, words",
    [
        (lambda P, R: (P[:, :, :1], R), ShapeError, "shape"),
        (lambda P, R: (P, R[:1]), ShapeError, "R must have shape"),
        (lambda P, R: (np.where(np.arange(2)[None, None, :] == 0, -P, P), R), ProbabilityError, "negative"),
        (lambda P, R: (P * np.nan, R), ProbabilityError, "NaN"),
        (lambda P, R: (P * 0.9, R), StochasticError, "sum to 0.9"),
        (lambda P, R: (P, R + np.inf), RewardError, "not finite"),
    ],
)
def test_validation_errors_name_the_entry(mutate, exc, words):
    base = two_state()
    P, R = mutate(base.P_dense().copy(), base.R_dense().copy() + 0.0)
    with pytest.raises(exc, match=words):
        TabularMDP(P, R, 0.9)


def test_stochastic_error_names_state_and_action():
    P = two_state().P_dense()
    P[0, 1, 0] = 0.4
    with pytest.raises(StochasticError, match=r"s=0 \(start\), a=1"):
        TabularMDP(P, np.zeros((2, 2)), 0.9, terminal=[1], state_labels=["start", "end"])


@pytest.mark.parametrize("gamma", [-0.1, 1.01, float("nan"), "x"])
def test_discount_outside_unit_interval(gamma):
    with pytest.raises(DiscountError):
        TabularMDP(two_state().P_dense(), np.zeros(2), gamma)


def test_terminal_with_outgoing_reward():
    R = np.zeros((2, 2))
    R[1, 0] = 3.0
    with pytest.raises(TerminalRewardError, match="terminal state s=1"):
        TabularMDP(two_state().P_dense(), R, 0.9, terminal=[1])


def test_empty_terminal_rows_get_self_loops():
    P = two_state().P_dense()
    P[1] = 0.0
    m = TabularMDP(P, np.zeros(2), 0.9, terminal=[1])
    assert m.P_dense()[1, :, 1].tolist() == [1.0, 1.0]


def test_policies():
    Q = np.array([[1.0, 1.0, 0.0], [0.0, 2.0, 2.0]])
    assert greedy(Q).tolist() == [0, 1]  # ties go to the lowest index
    pi = epsilon_greedy(Q, 0.3)
    assert np.allclose(pi.sum(axis=1), 1) and pi[0, 0] == pytest.approx(0.8)
    assert parse_policy("L↓ r|U", action_labels=["left", "down", "right", "up"]).tolist() == [0, 1, 2, 3]
    assert policy_matrix(np.array([1, 0]), 2, 2).tolist() == [[0, 1], [1, 0]]
