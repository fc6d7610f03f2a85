"""Exact answers a learning run is measured against: V*, and the true value of a policy.

Both come from :mod:`bellmanrl.planning` (its compiled value iteration and its exact policy
evaluation), so a learner is tracked against the same numbers ``bellmanrl solve`` prints.
Under ``gamma = 1`` an improper policy (one that, from some states, never reaches a terminal
state) is handled honestly: states that cannot reach termination get value 0 when every
reward they can collect is 0 (FrozenLake's holes-free loops), and NaN otherwise
(``evaluate_exact(..., improper="nan")``).
"""

from __future__ import annotations

import weakref

import numpy as np

from bellmanrl.errors import ConvergenceError
from bellmanrl.mdp.model import TabularMDP
from bellmanrl.mdp.policy import greedy
from bellmanrl.planning import evaluate_exact, value_iteration

#: Accuracy asked of value iteration for V* (the greedy policy's exact value then polishes it).
V_STAR_EPSILON = 1e-9


def evaluate_policy_exact(mdp: TabularMDP, policy: np.ndarray, gamma: float | None = None) -> np.ndarray:
    """``v_pi`` solving ``(I - gamma P_pi) v = r_pi`` (Sutton & Barto eq. 4.4), terminal states 0.

    NaN, under gamma = 1, where the policy loops forever collecting reward (see the module).
    Always sparse LU: tracking evaluates many policies, and on models of some 10,000 states LU
    is several times faster than GMRES (planning's ``"auto"`` choice there).
    """
    return evaluate_exact(_with_gamma(mdp, gamma), policy, method="direct", improper="nan")


def optimal_values(mdp: TabularMDP, gamma: float | None = None, epsilon: float = V_STAR_EPSILON) -> np.ndarray:
    """``V*`` by :func:`bellmanrl.planning.value_iteration`, then one exact evaluation.

    The greedy policy of the converged values is evaluated exactly and the element-wise
    larger of the two is returned, so the answer is exact whenever that policy is optimal.
    Cached per model, discount and ``epsilon`` (tuning loops solve each model once).

    Raises
    ------
    ConvergenceError
        When value iteration does not converge (e.g. unbounded values under gamma = 1).
    """
    m = _with_gamma(mdp, gamma)
    key = (m.gamma, float(epsilon))
    cached = _V_STAR.get(mdp, {}).get(key)
    if cached is not None:
        return cached.copy()
    res = value_iteration(m, epsilon=epsilon)
    if not res.converged:
        raise ConvergenceError(f"V* of {m!r} is not available: {res.stop_reason}")
    V = np.asarray(res.V, dtype=np.float64)
    v_pi = evaluate_policy_exact(m, greedy(m.q_from_v(V)))
    if np.all(np.isfinite(v_pi)):
        V = np.maximum(V, v_pi)
    try:
        _V_STAR.setdefault(mdp, {})[key] = V.copy()
    except TypeError:  # pragma: no cover - an object that cannot be weakly referenced
        pass
    return V


#: V* per model and (discount, epsilon), so repeated learning runs (tuning loops) solve each model once.
_V_STAR: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _with_gamma(mdp: TabularMDP, gamma: float | None) -> TabularMDP:
    return mdp if gamma is None or float(gamma) == mdp.gamma else mdp.with_gamma(gamma)


def greedy_policy(Q: np.ndarray) -> np.ndarray:
    """Greedy actions, lowest index on ties (the package's rule)."""
    return greedy(Q)


def start_value(mdp: TabularMDP, V: np.ndarray) -> float:
    """Expected value of the start state: ``sum_s initial(s) V(s)``."""
    return float(np.dot(mdp.initial, np.nan_to_num(V, nan=0.0)))


def compare_with_optimum(mdp: TabularMDP, policy: np.ndarray, gamma: float | None = None) -> dict:
    """The exact start value of a deterministic ``policy`` beside the optimum's, as plain data.

    ``value`` and ``optimal`` are start-state values (``initial . v``) under ``gamma`` (the
    model's own by default); ``share`` is ``value / optimal`` when the optimum is positive,
    ``regret`` is ``optimal - value``. This is the ``exact`` entry of ``bellmanrl evaluate``
    and of the agents' ``evaluate``, for deep and tabular learners alike.
    """
    m = _with_gamma(mdp, gamma)
    policy = np.asarray(policy, dtype=np.int64).reshape(-1)
    value = start_value(m, evaluate_policy_exact(m, policy))
    optimal = start_value(m, optimal_values(mdp, gamma))
    return {
        "value": value,
        "optimal": optimal,
        "share": value / optimal if optimal > 0 and np.isfinite(value) else None,
        "regret": optimal - value,
        "gamma": float(m.gamma),
        "policy": policy.tolist(),
    }
