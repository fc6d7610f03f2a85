"""Pure Bellman backups, stopping bounds and the tie rule, on hand-computed numbers."""

import numpy as np
import pytest

from bellmanrl.mdp import TabularMDP
from bellmanrl.planning import (
    bellman_residual,
    expectation_backup,
    extract_policy,
    greedy_loss_bound,
    improve_policy,
    optimality_backup,
    q_backup,
    q_from_v,
    value_error_bound,
    vi_threshold,
)

# Two states, two actions. From s0: a0 stays (r=1), a1 goes to s1 w.p. 0.5 (r=2) or stays (r=0).
# From s1: a0 goes to s0 (r=-1), a1 stays (r=3).
P = np.zeros((2, 2, 2))
R = np.zeros((2, 2, 2))
P[0, 0, 0] = 1.0
R[0, 0, 0] = 1.0
P[0, 1, 1], P[0, 1, 0] = 0.5, 0.5
R[0, 1, 1] = 2.0
P[1, 0, 0] = 1.0
R[1, 0, 0] = -1.0
P[1, 1, 1] = 1.0
R[1, 1, 1] = 3.0
V = np.array([10.0, 20.0])
GAMMA = 0.9


def test_q_backup_hand_numbers():
    Q = q_backup(P, R, V, GAMMA)
    # Q(0,0) = 1 + 0.9*10 = 10; Q(0,1) = 0.5*(2 + 18) + 0.5*(0 + 9) = 14.5
    # Q(1,0) = -1 + 9 = 8; Q(1,1) = 3 + 18 = 21
    np.testing.assert_allclose(Q, [[10.0, 14.5], [8.0, 21.0]])


def test_expectation_and_optimality_backups():
    Q = np.array([[10.0, 14.5], [8.0, 21.0]])
    np.testing.assert_allclose(optimality_backup(Q), [14.5, 21.0])
    pi = np.array([[0.5, 0.5], [0.25, 0.75]])
    np.testing.assert_allclose(expectation_backup(Q, pi), [12.25, 17.75])
    assert bellman_residual([14.5, 21.0], V) == pytest.approx(4.5)


def test_model_lookahead_matches_pure_backup_and_ignores_terminal_successors():
    mdp = TabularMDP(P, R, GAMMA)
    np.testing.assert_allclose(q_from_v(mdp, V), q_backup(P, R, V, GAMMA))
    # Make s1 terminal: its value counts as 0 and its own row is zero; rewards into it stay.
    P2, R2 = P.copy(), R.copy()
    R2[1] = 0.0
    term = TabularMDP(P2, R2, GAMMA, terminal=[1])
    Q = q_from_v(term, V)
    np.testing.assert_allclose(Q, [[10.0, 0.5 * 2.0 + 0.5 * 9.0], [0.0, 0.0]])


def test_pure_backup_equals_compiled_kernel_on_random_model():
    rng = np.random.default_rng(3)
    S, A = 7, 3
    Pr = rng.random((S, A, S)) * (rng.random((S, A, S)) < 0.5) + 1e-9
    Pr /= Pr.sum(axis=2, keepdims=True)
    Rr = rng.normal(size=(S, A, S))
    Vr = rng.normal(size=S)
    mdp = TabularMDP(Pr, Rr, 0.7)
    np.testing.assert_allclose(q_from_v(mdp, Vr), q_backup(Pr, Rr, Vr, 0.7), atol=1e-12)


def test_stopping_bounds():
    assert vi_threshold(1e-6, 0.99) == pytest.approx(1e-6 * 0.01 / 1.98)
    assert vi_threshold(0.1, 0.5) == pytest.approx(0.05)
    assert vi_threshold(1e-3, 1.0) == 1e-3  # gamma = 1: the change itself
    assert value_error_bound(0.01, 0.9) == pytest.approx(0.1)
    assert greedy_loss_bound(0.01, 0.9) == pytest.approx(0.18)
    assert value_error_bound(0.01, 1.0) == float("inf")


def test_greedy_tie_rule_lowest_index_and_change_report():
    mdp = TabularMDP(P, R, GAMMA)
    # V chosen so that in s0 both actions tie: Q(0,0) = 1 + .9 v0, Q(0,1) = 1 + .45 v0 + .45 v1.
    Vt = np.array([0.0, 0.0])  # Q(0,.) = [1, 1]; Q(1,.) = [-1, 3]
    Q = q_from_v(mdp, Vt)
    np.testing.assert_allclose(Q[0], [1.0, 1.0])
    assert extract_policy(mdp, Vt).tolist() == [0, 1]
    step = improve_policy(mdp, Vt)
    assert step.policy.tolist() == [0, 1] and step.changed
    # With a current policy, a tie keeps the current action and reports no change there.
    new, changed = improve_policy(mdp, Vt, policy=np.array([1, 1]))
    assert new.tolist() == [1, 1] and changed is False
    step = improve_policy(mdp, Vt, policy=np.array([1, 0]))
    assert step.policy.tolist() == [1, 1] and step.changed and step.n_changed == 1


def test_compiled_improvement_follows_the_same_rule_as_improve_policy():
    from bellmanrl.planning import kernels

    rng = np.random.default_rng(11)
    S, A = 40, 3
    Pr = rng.random((S, A, S))
    Pr /= Pr.sum(axis=2, keepdims=True)
    Rr = np.round(rng.random((S, A, S)) * 2) / 2  # coarse rewards: many exact ties
    mdp = TabularMDP(Pr * 0 + 1.0 / S, Rr, 0.5)  # uniform successors: Q ties wherever rewards tie
    V = rng.random(S)
    old = rng.integers(0, A, size=S)
    for atol in (1e-12, 0.3):
        new, n, res, r0, Qk = kernels.improve(kernels.effective_arrays(mdp), V, mdp.gamma, old, atol)
        ref = improve_policy(mdp, V, policy=old, atol=atol)
        assert new.tolist() == ref.policy.tolist() and n == ref.n_changed
        Q = q_from_v(mdp, V)
        assert res == pytest.approx(np.max(np.abs(Q.max(axis=1) - V)))
        np.testing.assert_allclose(r0, Q[np.arange(S), new] - V)
        np.testing.assert_allclose(Qk, Q, atol=1e-14)


@pytest.mark.parametrize("n", [7, 300_000])  # the serial kernel and the parallel one (chunks of states)
def test_gram_schmidt_projection_pass(n):
    from bellmanrl.planning import kernels

    rng = np.random.default_rng(n)
    B = rng.standard_normal((5, n))
    w = rng.standard_normal(n)
    h = np.array([0.5, -2.0, 1.0])
    # coefficients only: w untouched
    w0 = w.copy()
    coef, norm, total = kernels.project(B, 3, w0)
    assert np.array_equal(w0, w)
    np.testing.assert_allclose(coef, B[:3] @ w, rtol=1e-12, atol=1e-9)
    assert norm == pytest.approx(np.linalg.norm(w), rel=1e-12)
    assert total == pytest.approx(w.sum(), rel=1e-9, abs=1e-9)
    # subtract h @ B[:3] in place, then the coefficients and norm of the result
    ref = w - h @ B[:3]
    coef, norm, total = kernels.project(B, 3, w0, h)
    np.testing.assert_allclose(w0, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(coef, B[:3] @ ref, rtol=1e-12, atol=1e-9)
    assert norm == pytest.approx(np.linalg.norm(ref), rel=1e-12)
    _, norm2, total2 = kernels.project(B, 3, w0, np.zeros(3), dots=False)
    assert norm2 == pytest.approx(norm, rel=1e-14)
    assert total2 == pytest.approx(ref.sum(), rel=1e-9, abs=1e-9)



def test_shifted_policy_operator_by_hand():
    # P_pi of two states, the second leaking 0.5 to termination; gamma 0.5, shift 2:
    # (I - gamma P)(V + 2) with V = (1, 3): V + 2 = (3, 5), P (V + 2) = (0.25*3 + 0.75*5, 0.5*3) = (4.5, 1.5),
    # so the product is (3 - 2.25, 5 - 0.75) = (0.75, 4.25).
    from bellmanrl.mdp.model import CSRArrays
    from bellmanrl.planning import kernels

    pol = CSRArrays(np.array([0, 2, 3]), np.array([0, 1, 0], dtype=np.int32), np.array([0.25, 0.75, 0.5]),
                    np.zeros(2), 2, 1)
    out = np.full(2, np.nan)
    got = kernels.apply_I_minus_gamma_P(pol, np.array([1.0, 3.0]), 0.5, 2.0, out)
    assert got is out
    np.testing.assert_allclose(got, [0.75, 4.25], rtol=0, atol=1e-15)
    np.testing.assert_allclose(kernels.apply_I_minus_gamma_P(pol, np.array([1.0, 3.0]), 0.5), [-0.25, 2.75])  # (1 - 0.5 * 2.5, 3 - 0.5 * 0.5)


@pytest.mark.parametrize("S", [50, 60_000])  # the serial kernels and the parallel ones (rows >= PARALLEL_MIN_ROWS)
def test_reused_buffers_give_the_fresh_results(S):
    from bellmanrl.planning import kernels
    from bellmanrl.planning.random_models import random_sparse_mdp

    mdp = random_sparse_mdp(S, seed=3)
    arr = kernels.effective_arrays(mdp)
    rng = np.random.default_rng(4)
    V = rng.random(S) * 10
    pi1, pi2 = rng.integers(0, 4, size=S), rng.integers(0, 4, size=S)
    fresh = kernels.deterministic_policy_arrays(arr, pi2)
    reused = kernels.deterministic_policy_arrays(arr, pi2, out=kernels.deterministic_policy_arrays(arr, pi1))
    for name in ("indptr", "indices", "data", "reward"):
        assert np.array_equal(getattr(reused, name), getattr(fresh, name)), name
    P_pi = mdp.P_csr[np.arange(S) * 4 + pi2]  # the policy's rows by SciPy's own indexing
    np.testing.assert_allclose(kernels.apply_I_minus_gamma_P(reused, V, mdp.gamma), V - mdp.gamma * (P_pi @ V),
                               atol=1e-12)
    bufs = (np.full(S, -1, dtype=np.int64), np.full(S, np.nan), np.full(S * 4, np.nan))
    got = kernels.improve(arr, V, mdp.gamma, pi1, 1e-9, out=bufs)
    ref = kernels.improve(arr, V, mdp.gamma, pi1, 1e-9)
    assert got[0] is bufs[0] and np.array_equal(got[0], ref[0]) and got[1] == ref[1] and got[2] == ref[2]
    assert np.array_equal(got[3], ref[3]) and np.array_equal(got[4], ref[4])
    # without a Q buffer: the same choice, residual and r0, and no Q
    no_q = kernels.improve(arr, V, mdp.gamma, pi1, 1e-9, out=(np.empty(S, dtype=np.int64), np.empty(S), None))
    assert no_q[4] is None and np.array_equal(no_q[0], ref[0]) and no_q[1:3] == ref[1:3]
    assert np.array_equal(no_q[3], ref[3])


@pytest.mark.parametrize("gamma", [0.9, 0.999])
def test_deflated_gmres_with_reused_buffers_solves_the_policy_system(gamma):
    # GMRES with the constant deflation applied inside the products, two solves on one workspace,
    # against SciPy's sparse LU of (I - gamma P_pi) v = r_pi.
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from bellmanrl.planning import kernels, krylov
    from bellmanrl.planning.random_models import random_sparse_mdp

    S = 3000
    mdp = random_sparse_mdp(S, seed=5, gamma=gamma)
    arr = kernels.effective_arrays(mdp)
    work = krylov.GmresWork(S, restart=10)
    c = krylov.constant_deflation_coefficient(gamma)
    for seed in (6, 7):
        pi = np.random.default_rng(seed).integers(0, 4, size=S)
        pol = kernels.deterministic_policy_arrays(arr, pi)
        exact = spla.spsolve((sp.identity(S, format="csc") - gamma * mdp.P_csr[np.arange(S) * 4 + pi]).tocsc(),
                             pol.reward)
        x, res, used = krylov.gmres(lambda v, shift, out: kernels.apply_I_minus_gamma_P(pol, v, gamma, shift, out),
                                    pol.reward, np.zeros(S), 1e-10, deflation=c, work=work)
        assert res <= 1e-10
        assert np.max(np.abs(x - exact)) <= 1e-10 / (1 - gamma) * 1.01
        assert used < 60  # deflated: the constant direction does not cost 1 / (1 - gamma) products



@pytest.mark.parametrize("n", [50, 3000])  # the serial kernel, and (with the threshold lowered) the parallel one
def test_fused_policy_residual_equals_the_product_and_its_norms(n, monkeypatch):
    from bellmanrl.planning import kernels
    from bellmanrl.planning.random_models import random_sparse_mdp

    if n > 50:
        monkeypatch.setattr(kernels, "PARALLEL_MIN_ROWS", 100)  # several chunks of states
    mdp = random_sparse_mdp(n, seed=8)
    pi = np.random.default_rng(9).integers(0, 4, size=n)
    pol = kernels.deterministic_policy_arrays(kernels.effective_arrays(mdp), pi)
    x = np.random.default_rng(10).random(n) * 50
    b = np.random.default_rng(11).random(n)
    ref = b - kernels.apply_I_minus_gamma_P(pol, x, mdp.gamma)
    out = np.full(n, np.nan)
    norm2, norm_inf, total = kernels.policy_residual(pol, x, mdp.gamma, b, out)
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-13)
    assert norm2 == pytest.approx(np.linalg.norm(ref), rel=1e-12)
    assert norm_inf == pytest.approx(np.max(np.abs(ref)), rel=1e-12)
    assert total == pytest.approx(ref.sum(), rel=1e-9, abs=1e-12)
    y = x.copy()
    kernels.add_shifted(y, out, 0.25)
    np.testing.assert_allclose(y, x + ref + 0.25, rtol=0, atol=1e-13)


def test_policy_rows_rewritten_where_the_action_changed(monkeypatch):
    # Rows of unequal length (a slippery grid's moves merge at the walls; moves into a terminal
    # are cut). A changed row that fits the state's slot is rewritten in place (a shorter one
    # padded with zero-probability self-transitions); a longer one rebuilds the arrays, unless
    # they were built padded to the longest row of each state.
    import scipy.sparse as sp

    from bellmanrl.envs import gridworld_mdp
    from bellmanrl.planning import kernels

    mdp = gridworld_mdp(success_prob=0.8)
    arr = kernels.effective_arrays(mdp)
    S, A = mdp.n_states, mdp.n_actions
    lengths = np.diff(arr.indptr).reshape(S, A)

    def dense(pol):
        return sp.csr_matrix((pol.data, pol.indices, pol.indptr), shape=(S, S)).toarray()

    def expected(pi):
        return mdp.P_csr[np.arange(S) * A + pi].toarray() * ~mdp.terminal[None, :], arr.reward[np.arange(S) * A + pi]

    pi1 = np.argmin(lengths, axis=1)  # the shortest row of every state
    grow = np.flatnonzero(lengths.max(axis=1) > lengths.min(axis=1))
    assert grow.size >= 2
    pi2 = pi1.copy()
    pi2[grow] = np.argmax(lengths[grow], axis=1)  # longer rows: no room unless padded
    # this grid's longest rows hold more than 5% more entries than its shortest: padding them
    # is refused by default (every product would read the room), allowed when the limit is lifted
    assert lengths.max(axis=1).sum() > kernels.PADDING_MAX * lengths.min(axis=1).sum()
    refused = kernels.deterministic_policy_arrays(arr, pi1, padded=True)
    np.testing.assert_array_equal(np.diff(refused.indptr), lengths.min(axis=1))
    monkeypatch.setattr(kernels, "PADDING_MAX", np.inf)
    for padded in (False, True):
        for old, new in ((pi1, pi2), (pi2, pi1)):
            out = kernels.deterministic_policy_arrays(arr, old, padded=padded)
            nnz = out.indices.shape[0]
            got = kernels.deterministic_policy_arrays(arr, new, out=out, out_policy=old)
            P, r = expected(new)
            np.testing.assert_array_equal(dense(got), P)
            np.testing.assert_array_equal(got.reward, r)
            if padded or old is pi2:  # shrinking rows always fit; growing ones only padded
                assert got is out and got.indices.shape[0] == nnz
            else:  # rebuilt to the new rows' own lengths
                np.testing.assert_array_equal(np.diff(got.indptr), lengths[np.arange(S), new])
    padded = kernels.deterministic_policy_arrays(arr, pi1, padded=True)
    np.testing.assert_array_equal(np.diff(padded.indptr), lengths.max(axis=1))
    np.testing.assert_array_equal(dense(padded), expected(pi1)[0])


@pytest.mark.parametrize("gamma", [0.9, 0.999])
def test_deflated_richardson_solves_a_well_mixing_policy_system(gamma):
    # A random model's chain mixes fast: Richardson with the constant deflation needs no GMRES,
    # and its residual is the true one of the returned x.
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from bellmanrl.planning import kernels, krylov
    from bellmanrl.planning.random_models import random_sparse_mdp

    S = 3000
    mdp = random_sparse_mdp(S, seed=5, gamma=gamma)
    pi = np.random.default_rng(6).integers(0, 4, size=S)
    pol = kernels.deterministic_policy_arrays(kernels.effective_arrays(mdp), pi)
    exact = spla.spsolve((sp.identity(S, format="csc") - gamma * mdp.P_csr[np.arange(S) * 4 + pi]).tocsc(), pol.reward)
    work = krylov.GmresWork(S)
    x, r, res, used, slow = krylov.richardson(lambda v, out: kernels.policy_residual(pol, v, gamma, pol.reward, out),
                                              np.zeros(S), 1e-10, deflation=krylov.constant_deflation_coefficient(gamma),
                                              work=work)
    assert not slow and not work.richardson_slow and res <= 1e-10
    np.testing.assert_allclose(r, pol.reward - kernels.apply_I_minus_gamma_P(pol, x, gamma), rtol=0, atol=1e-14)
    assert np.max(np.abs(r)) == res
    assert np.max(np.abs(x - exact)) <= 1e-10 / (1 - gamma) * 1.01
    assert used < 60  # about 0.6 a product: the constant direction (eigenvalue 1 - gamma) is deflated


def test_slowly_mixing_chain_hands_over_to_gmres():
    # A random walk on a ring: its second eigenvalue is close to 1, so Richardson's residual shrinks
    # by nearly gamma a step; it must stop within a few products and GMRES must finish the solve.
    from bellmanrl.mdp import TabularMDP
    from bellmanrl.planning import evaluate_exact, kernels, krylov

    S, gamma = 3000, 0.999
    P = np.zeros((S, 1, S))
    idx = np.arange(S)
    P[idx, 0, (idx + 1) % S] = 0.5
    P[idx, 0, (idx - 1) % S] = 0.5
    R = np.sin(2 * np.pi * idx / S)[:, None]  # a slow mode: the hard direction for Richardson
    mdp = TabularMDP(P, R, gamma)
    pol = kernels.deterministic_policy_arrays(kernels.effective_arrays(mdp), np.zeros(S, dtype=np.int64))
    work = krylov.GmresWork(S)
    x, r, res, used, slow = krylov.richardson(lambda v, out: kernels.policy_residual(pol, v, gamma, pol.reward, out),
                                              np.zeros(S), 1e-9, deflation=krylov.constant_deflation_coefficient(gamma),
                                              work=work)
    assert slow and work.richardson_slow and res > 1e-9 and used <= 4
    V = evaluate_exact(mdp, np.zeros(S, dtype=np.int64), method="krylov", tol=1e-9)
    V_lu = evaluate_exact(mdp, np.zeros(S, dtype=np.int64), method="direct")
    assert np.max(np.abs(V - V_lu)) <= 1e-9 / (1 - gamma) * 1.01
