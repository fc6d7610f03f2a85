"""Value, policy and modified policy iteration agree; honest stopping; gamma = 1 and improper policies."""

import numpy as np
import pytest

from bellmanrl.envs import make_mdp
from bellmanrl.errors import ConfigError, ImproperPolicyError, PolicyError
from bellmanrl.mdp import TabularMDP, parse_policy
from bellmanrl.planning import (
    evaluate_exact,
    evaluate_policy,
    modified_policy_iteration,
    never_terminating,
    policy_iteration,
    proper_start_policy,
    q_from_v,
    value_iteration,
)
from bellmanrl.planning.evaluation import policy_arrays
from bellmanrl.planning.random_models import random_sparse_mdp


@pytest.fixture(scope="module")
def random_model():
    return random_sparse_mdp(300, n_actions=4, n_successors=4, gamma=0.95, seed=7)


def _bellman_residual(mdp, V):
    return float(np.max(np.abs(q_from_v(mdp, V).max(axis=1) - V)))


def test_solvers_agree_with_each_other_and_with_exact_evaluation(random_model):
    mdp, eps = random_model, 1e-6
    exact = policy_iteration(mdp, evaluation="direct", epsilon=eps)
    assert exact.converged and exact.residual < 1e-10
    V_star = exact.V
    results = [
        value_iteration(mdp, epsilon=eps),
        value_iteration(mdp, epsilon=eps, method="gauss-seidel"),
        modified_policy_iteration(mdp, m=5, epsilon=eps),
        policy_iteration(mdp, evaluation="krylov", epsilon=eps),
    ]
    for res in results:
        assert res.converged, res.stop_reason
        assert np.max(np.abs(res.V - V_star)) < eps / 2, res.algo
        assert res.residual <= res.threshold
        # The policy each returns is epsilon-optimal when evaluated exactly.
        V_pi = evaluate_exact(mdp, res.policy)
        assert np.max(V_star - V_pi) < eps, res.algo
        assert np.array_equal(res.policy, exact.policy), res.algo  # random rewards: no ties
        assert res.residuals.shape == (res.iterations,) and res.wall_time > 0


def test_vi_result_object_and_history(random_model):
    res = value_iteration(random_model, epsilon=1e-3, return_history=True)
    assert len(res.history) == res.iterations + 1 and np.all(res.history[0] == 0)
    np.testing.assert_allclose(res.history[-1], res.V)
    # residual[k] is ||V_k+1 - V_k|| and it shrinks at least by gamma per sweep
    h = res.history
    assert res.residuals[3] == pytest.approx(np.max(np.abs(h[4] - h[3])))
    assert np.all(res.residuals[1:] <= 0.95 * res.residuals[:-1] * (1 + 1e-9))
    assert res.Q.shape == (300, 4) and res.policy.dtype.kind == "i"


def test_unconverged_is_reported_not_presented_as_optimal(random_model):
    res = value_iteration(random_model, epsilon=1e-9, max_iter=5)
    assert not res.converged and "budget" in res.stop_reason and res.iterations == 5
    assert res.residual > res.threshold
    res = modified_policy_iteration(random_model, epsilon=1e-9, max_iter=2)
    assert not res.converged
    res = evaluate_policy(random_model, np.zeros(300, dtype=int), theta=1e-12, max_iter=3)
    assert not res.converged and res.iterations == 3
    res = policy_iteration(random_model, max_iter=1)
    assert not res.converged and "still change" in res.stop_reason


def test_large_model_uses_parallel_kernels_and_krylov(monkeypatch):
    from bellmanrl.planning import kernels

    monkeypatch.setattr(kernels, "PARALLEL_MIN_ROWS", 1000)  # take the parallel code path at this size
    mdp = random_sparse_mdp(6000, gamma=0.99, seed=1)
    res = policy_iteration(mdp, evaluation="krylov", epsilon=1e-6)
    assert res.converged and res.residual <= res.threshold and res.extra["krylov_iterations"] > 0
    # the certificate (taken from the last improvement pass) is the residual of an independent backup
    assert res.residual == pytest.approx(float(np.max(np.abs(mdp.q_from_v(res.V).max(axis=1) - res.V))),
                                         rel=1e-9, abs=1e-13)
    vi = value_iteration(mdp, epsilon=1e-2)
    assert vi.converged and np.max(np.abs(vi.V - res.V)) < 1e-2 / 2
    gs = value_iteration(mdp, epsilon=1e-2, method="gauss-seidel")
    assert gs.converged and gs.iterations < vi.iterations and np.max(np.abs(gs.V - res.V)) < 1e-2 / 2
    pi = res.policy
    np.testing.assert_allclose(evaluate_policy(mdp, pi, theta=1e-9).V, evaluate_exact(mdp, pi), atol=1e-9 / 0.01)
    monkeypatch.setattr(kernels, "PARALLEL_MIN_ROWS", 10**9)  # serial kernels give the same numbers
    serial = policy_iteration(mdp, evaluation="krylov", epsilon=1e-6)
    assert np.array_equal(serial.policy, res.policy) and np.max(np.abs(serial.V - res.V)) < 1e-8


def test_evaluation_methods_share_the_fixed_point(random_model):
    rng = np.random.default_rng(0)
    pi = rng.dirichlet(np.ones(4), size=300)  # stochastic policy
    exact = evaluate_exact(random_model, pi)
    for method in ("synchronous", "in-place"):
        res = evaluate_policy(random_model, pi, theta=1e-10, method=method)
        assert res.converged
        np.testing.assert_allclose(res.V, exact, atol=1e-8 / (1 - 0.95))
    det = np.argmax(pi, axis=1)
    np.testing.assert_allclose(evaluate_exact(random_model, det, method="krylov"),
                               evaluate_exact(random_model, det, method="direct"), atol=1e-9)


def test_gamma_zero_is_one_backup():
    mdp = random_sparse_mdp(20, gamma=0.0, seed=2)
    res = value_iteration(mdp)
    np.testing.assert_allclose(res.V, mdp.r_sa.max(axis=1))
    assert res.converged and res.iterations == 1


# ---------------------------------------------------------------------- gamma = 1
def test_improper_policy_under_gamma_one_is_reported():
    mdp = make_mdp("bellmanrl/SuttonGrid4x4-v0")  # -1 per move, gamma 1
    right = parse_policy("R" * 16, mdp)  # the right column bumps the wall forever (except 15)
    with pytest.raises(ImproperPolicyError, match="never reaches a terminal state"):
        evaluate_policy(mdp, right)
    with pytest.raises(ImproperPolicyError):
        evaluate_exact(mdp, right)
    with pytest.raises(ImproperPolicyError, match="start policy"):
        policy_iteration(mdp, policy0=right)
    loops = never_terminating(policy_arrays(mdp, right))
    # 0 is terminal; rows 0-2 walk into the right wall and stay; the bottom row walks into terminal 15.
    assert loops.tolist() == [False, True, True, True] + [True] * 8 + [False] * 4


def test_improper_nan_marks_only_the_diverging_states():
    # s0 loops with reward -1; s1 loops with reward 0; s2 steps to s0 or to the terminal s3.
    P = np.zeros((4, 1, 4))
    P[0, 0, 0] = P[1, 0, 1] = P[3, 0, 3] = 1.0
    P[2, 0, 0] = P[2, 0, 3] = 0.5
    R = np.zeros((4, 1, 4))
    R[0, 0, 0] = -1.0
    R[2, 0, 3] = 2.0
    mdp = TabularMDP(P, R, 1.0, terminal=[3])
    pi = np.zeros(4, dtype=int)
    with pytest.raises(ImproperPolicyError):
        evaluate_exact(mdp, pi)
    V = evaluate_exact(mdp, pi, improper="nan")
    assert np.isnan(V[0])
    # the zero-reward loop is worth 0; s2, which can terminate, is solved with s0 counted as 0
    assert V[1] == 0.0 and V[2] == pytest.approx(1.0) and V[3] == 0.0
    with pytest.raises(ConfigError, match="improper"):
        evaluate_exact(mdp, pi, improper="ignore")


def test_zero_reward_loops_are_finite_under_gamma_one():
    mdp = make_mdp("bellmanrl/FrozenLake-v0", map_name="4x4", is_slippery=False)  # gamma 1
    left = np.zeros(16, dtype=int)  # bumps the left edge forever, reward 0
    V = evaluate_exact(mdp, left)
    assert np.all(V == 0)
    res = evaluate_policy(mdp, left)
    assert res.converged and np.all(res.V == 0)
    opt = policy_iteration(mdp)  # default start is a proper (shortest-path) policy
    assert opt.converged and opt.V[0] == 1.0


def test_proper_start_policy_reaches_terminals():
    mdp = make_mdp("bellmanrl/SuttonGrid4x4-v0")
    pi = proper_start_policy(mdp)
    assert not never_terminating(policy_arrays(mdp, pi)).any()
    evaluate_exact(mdp, pi)  # no ImproperPolicyError


def _reward_loop_model():
    # s0 -a0-> s0 with reward +1 forever; s0 -a1-> terminal s1 with reward 0.
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0
    P[0, 1, 1] = 1.0
    P[1, :, 1] = 1.0
    R = np.zeros((2, 2, 2))
    R[0, 0, 0] = 1.0
    return TabularMDP(P, R, 1.0, terminal=[1])


def test_value_iteration_detects_unbounded_values_under_gamma_one():
    res = value_iteration(_reward_loop_model())
    assert not res.converged
    assert "unbounded" in res.stop_reason and res.iterations < 5000
    with pytest.raises(ImproperPolicyError):
        evaluate_policy(_reward_loop_model(), np.array([0, 0]))


def test_gamma_one_episodic_agreement():
    mdp = make_mdp("bellmanrl/FrozenLake-v0", map_name="8x8", is_slippery=True)
    pi = policy_iteration(mdp)
    vi = value_iteration(mdp, epsilon=1e-8)
    assert pi.converged and vi.converged
    np.testing.assert_allclose(vi.V, pi.V, atol=1e-5)
    assert "policy_gap" in vi.extra


# ---------------------------------------------------------------------- bad input
def test_bad_arguments_raise_named_errors(random_model):
    with pytest.raises(ConfigError):
        value_iteration(random_model, epsilon=0)
    with pytest.raises(ConfigError):
        value_iteration(random_model, method="sideways")
    with pytest.raises(ConfigError):
        evaluate_policy(random_model, np.zeros(300, dtype=int), method="async")
    with pytest.raises(ConfigError):
        modified_policy_iteration(random_model, m=-1)
    with pytest.raises(ConfigError):
        policy_iteration(random_model, evaluation="magic")
    with pytest.raises(PolicyError):
        evaluate_policy(random_model, np.zeros(5, dtype=int))
    with pytest.raises(PolicyError):
        evaluate_exact(random_model, np.full(300, 9))


@pytest.mark.parametrize("slippery", [True, False])
def test_krylov_and_lu_agree_under_gamma_one_with_zero_reward_loops(slippery):
    mdp = make_mdp("bellmanrl/FrozenLake-v0", map_name="8x8", is_slippery=slippery)  # gamma 1
    pol = np.random.default_rng(0).integers(0, 4, size=64)
    loops = never_terminating(policy_arrays(mdp, pol))
    assert loops.any() != slippery  # deterministic moves get stuck against walls; slippery ones do not
    V = evaluate_exact(mdp, pol, method="krylov")
    np.testing.assert_allclose(V, evaluate_exact(mdp, pol, method="direct"), atol=1e-9)
    assert np.all(V[loops] == 0)
