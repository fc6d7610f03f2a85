"""Hypothesis: on random MDPs every solver's V is within the bound it promises."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from bellmanrl.mdp import TabularMDP
from bellmanrl.planning import (
    evaluate_exact,
    evaluate_policy,
    modified_policy_iteration,
    policy_iteration,
    q_from_v,
    value_iteration,
    vi_threshold,
)


@st.composite
def mdps(draw):
    S = draw(st.integers(1, 8))
    A = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**31 - 1))
    gamma = draw(st.sampled_from([0.0, 0.3, 0.7, 0.9, 0.97]))
    rng = np.random.default_rng(seed)
    mask = rng.random((S, A, S)) < draw(st.sampled_from([0.3, 1.0]))
    mask[np.arange(S), :, rng.integers(0, S, size=S)] = True  # every row has a successor
    P = rng.random((S, A, S)) * mask
    P /= P.sum(axis=2, keepdims=True)
    R = rng.normal(scale=draw(st.sampled_from([1.0, 10.0])), size=(S, A, S)) * mask
    n_term = draw(st.integers(0, max(0, S - 1)))
    terminal = rng.choice(S, size=n_term, replace=False)
    R[terminal] = 0.0
    return TabularMDP(P, R, gamma, terminal=terminal)


def residual(mdp, V):
    return float(np.max(np.abs(q_from_v(mdp, V).max(axis=1) - V))) if V.size else 0.0


@settings(max_examples=60, deadline=None, derandomize=True)
@given(mdp=mdps(), eps=st.sampled_from([1e-2, 1e-4, 1e-7]))
def test_optimality_solvers_keep_their_promise(mdp, eps):
    V_star = policy_iteration(mdp, evaluation="direct", epsilon=1e-9).V
    thr = vi_threshold(eps, mdp.gamma)
    for res in (value_iteration(mdp, epsilon=eps), value_iteration(mdp, epsilon=eps, method="gauss-seidel"),
                modified_policy_iteration(mdp, m=3, epsilon=eps), policy_iteration(mdp, epsilon=eps)):
        assert res.converged, res.stop_reason
        # The certificate is recomputed here, independently of the solver's own bookkeeping.
        r = residual(mdp, res.V)
        assert r <= thr * (1 + 1e-9) + 1e-12, res.algo
        assert abs(r - res.residual) <= 1e-12 + 1e-9 * r
        # ... and it implies what it promises: V within eps/2 of V*, greedy policy eps-optimal.
        assert np.max(np.abs(res.V - V_star)) <= eps / 2 + 1e-9, res.algo
        assert np.max(V_star - evaluate_exact(mdp, res.policy)) <= eps + 1e-9, res.algo


@settings(max_examples=40, deadline=None, derandomize=True)
@given(mdp=mdps(), theta=st.sampled_from([1e-3, 1e-8]), seed=st.integers(0, 1000))
def test_evaluation_error_bound_holds(mdp, theta, seed):
    pi = np.random.default_rng(seed).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    exact = evaluate_exact(mdp, pi)
    for method in ("synchronous", "in-place"):
        res = evaluate_policy(mdp, pi, theta=theta, method=method)
        assert res.converged
        # (the bound is tight for one state, so allow for rounding of V ~ r / (1 - gamma))
        assert np.max(np.abs(res.V - exact)) <= res.error_bound * (1 + 1e-9) + 1e-10
