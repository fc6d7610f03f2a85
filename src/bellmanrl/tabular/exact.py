"""Exact answers a learning run is measured against: V*, and the true value of a policy.

Small, dependency-free solvers over :class:`~bellmanrl.mdp.TabularMDP` (sparse linear solves
and value iteration), so that tracking a learner costs no compilation. Under ``gamma = 1``
an improper policy (one that, from some states, never reaches a terminal state) is handled
honestly: states that cannot reach termination get value 0 when every reward they can
collect is 0 (FrozenLake's holes-free loops), and NaN otherwise.
"""

from __future__ import annotations

import weakref

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from bellmanrl.mdp.model import TabularMDP


def evaluate_policy_exact(mdp: TabularMDP, policy: np.ndarray, gamma: float | None = None) -> np.ndarray:
    """``v_pi`` solving ``(I - gamma P_pi) v = r_pi`` (Sutton & Barto eq. 4.4), terminal states 0."""
    g = mdp.gamma if gamma is None else float(gamma)
    P_pi, r_pi = mdp.policy_model(policy)
    S = mdp.n_states
    if g < 1.0:
        A = sp.identity(S, format="csc") - g * P_pi.tocsc()
        return np.asarray(spla.spsolve(A, r_pi), dtype=np.float64).reshape(S)
    # gamma = 1: solve only over states that can reach termination.
    leak = 1.0 - np.asarray(P_pi.sum(axis=1)).ravel()
    proper = (leak > 1e-12) & ~mdp.terminal
    rev = P_pi.T.tocsr()
    frontier = list(np.flatnonzero(proper))
    while frontier:
        nxt = []
        for s in frontier:
            for p in rev.indices[rev.indptr[s] : rev.indptr[s + 1]]:
                if not proper[p] and not mdp.terminal[p]:
                    proper[p] = True
                    nxt.append(p)
        frontier = nxt
    v = np.zeros(S)
    stuck = ~proper & ~mdp.terminal
    if stuck.any() and np.any(r_pi[stuck] != 0.0):
        v[stuck] = np.nan
    idx = np.flatnonzero(proper)
    if idx.size:
        P_tt = P_pi[idx][:, idx]
        A = sp.identity(idx.size, format="csc") - P_tt.tocsc()
        v[idx] = np.asarray(spla.spsolve(A, r_pi[idx]), dtype=np.float64).reshape(idx.size)
    return v


def optimal_values(mdp: TabularMDP, gamma: float | None = None, tol: float = 1e-12, max_iter: int = 200_000) -> np.ndarray:
    """``V*`` by value iteration to a Bellman residual below ``tol``, then one exact evaluation.

    The greedy policy of the converged values is evaluated exactly and the element-wise
    larger of the two is returned, so the answer is exact whenever that policy is optimal.
    """
    g = mdp.gamma if gamma is None else float(gamma)
    cached = _V_STAR.get(mdp, {}).get((g, tol))
    if cached is not None:
        return cached.copy()
    m = mdp if g == mdp.gamma else mdp.with_gamma(g)
    V = _planning_values(m)
    if V is None:
        V = _value_iteration(m, tol, max_iter)
    try:
        _V_STAR.setdefault(mdp, {})[(g, tol)] = V.copy()
    except TypeError:  # pragma: no cover - an object that cannot be weakly referenced
        pass
    return V


#: V* per model and discount, so repeated learning runs (tuning loops) solve each model once.
_V_STAR: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _value_iteration(m: TabularMDP, tol: float, max_iter: int) -> np.ndarray:
    V = np.zeros(m.n_states)
    for _ in range(max_iter):
        V_new = m.bellman_optimality(V)
        V_new[m.terminal] = 0.0
        if np.max(np.abs(V_new - V)) < tol:
            V = V_new
            break
        V = V_new
    pi = greedy_policy(m.q_from_v(V))
    v_pi = evaluate_policy_exact(m, pi)
    if np.all(np.isfinite(v_pi)):
        V = np.maximum(V, v_pi)
    return V


def _planning_values(m: TabularMDP) -> np.ndarray | None:
    """V* from :mod:`bellmanrl.planning` (compiled, fast on large models), polished by one exact
    evaluation of its greedy policy; None when planning is unavailable or does not converge."""
    if m.n_states <= 200:
        return None  # small models: the plain loop below is quicker than loading compiled kernels
    try:
        from bellmanrl.planning import value_iteration

        res = value_iteration(m, epsilon=1e-9)
    except Exception:  # noqa: BLE001 - fall back to the dependency-free solver
        return None
    if not getattr(res, "converged", False):
        return None
    V = np.asarray(res.V, dtype=np.float64)
    v_pi = evaluate_policy_exact(m, greedy_policy(m.q_from_v(V)))
    return np.maximum(V, v_pi) if np.all(np.isfinite(v_pi)) else V


def greedy_policy(Q: np.ndarray) -> np.ndarray:
    """Greedy actions, lowest index on ties (the package's rule)."""
    from bellmanrl.mdp.policy import greedy

    return greedy(Q)


def start_value(mdp: TabularMDP, V: np.ndarray) -> float:
    """Expected value of the start state: ``sum_s initial(s) V(s)``."""
    return float(np.dot(mdp.initial, np.nan_to_num(V, nan=0.0)))
