"""From values to actions: ``q_pi`` from ``v_pi``, policy improvement and policy extraction.

Tie rule: the greedy action is the lowest action index among those whose ``Q`` is within
``tol`` of the row maximum (:func:`bellmanrl.mdp.greedy`). Policy improvement with a current
policy keeps the current action unless another one is better by more than ``tol``, so policy
iteration stops on a stable policy instead of cycling between equally good actions
(Sutton & Barto, exercise 4.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bellmanrl.errors import PolicyError
from bellmanrl.mdp.model import TabularMDP
from bellmanrl.mdp.policy import greedy
from bellmanrl.planning import kernels

#: Default tie tolerance of greedy choices.
TIE_TOL = 1e-12


def q_from_v(mdp: TabularMDP, V: np.ndarray) -> np.ndarray:
    """``q(s, a) = r(s, a) + gamma sum_s' p(s'|s,a) v(s')`` as an ``(S, A)`` array (eq. 4.6)."""
    V = np.asarray(V, dtype=np.float64)
    if V.shape != (mdp.n_states,):
        raise PolicyError(f"values have shape {V.shape}, expected ({mdp.n_states},)")
    return kernels.q_values(kernels.effective_arrays(mdp), V, mdp.gamma)


def extract_policy(mdp: TabularMDP, V: np.ndarray, tol: float = TIE_TOL) -> np.ndarray:
    """The greedy policy of ``V``: ``argmax_a q(s, a)``, lowest index on ties within ``tol``."""
    return greedy(q_from_v(mdp, V), tol=_scaled_tol(tol, V))


@dataclass(frozen=True)
class PolicyImprovement:
    """The outcome of one improvement step; unpacks as ``policy, changed``.

    Attributes
    ----------
    policy : numpy.ndarray
        The improved ``(S,)`` policy.
    changed : bool
        Whether any state's action changed.
    n_changed : int
        How many states changed action.
    Q : numpy.ndarray
        The ``(S, A)`` values the choice was made on.
    """

    policy: np.ndarray
    changed: bool
    n_changed: int
    Q: np.ndarray

    def __iter__(self):
        yield self.policy
        yield self.changed


def improve_policy(mdp: TabularMDP, V: np.ndarray, policy: np.ndarray | None = None, tol: float = TIE_TOL,
                   Q: np.ndarray | None = None, atol: float | None = None) -> PolicyImprovement:
    """Greedy improvement ``pi'(s) = argmax_a q(s, a)`` (Sutton & Barto section 4.2).

    Parameters
    ----------
    mdp : TabularMDP
    V : array_like
        Values to improve on (usually ``v_pi``).
    policy : array_like of int, optional
        The current deterministic policy. When given, a state keeps its action unless some
        action beats it by more than ``tol`` (then the lowest-index best action is taken);
        ``changed`` compares against it. Without it, the plain greedy policy is returned and
        ``changed`` is True.
    tol : float
        Tie tolerance, relative to ``max(1, |V|_inf)``.
    Q : array_like, optional
        Precomputed ``q_from_v(mdp, V)``.
    atol : float, optional
        Absolute tie tolerance, used instead of ``tol`` (policy iteration sets it from the
        accuracy of its evaluations).
    """
    if Q is None:
        Q = q_from_v(mdp, V)
    t = float(atol) if atol is not None else _scaled_tol(tol, V)
    new = greedy(Q, tol=t)
    if policy is None:
        return PolicyImprovement(new, True, mdp.n_states, Q)
    old = np.asarray(policy)
    if old.shape != (mdp.n_states,) or not np.issubdtype(old.dtype, np.integer):
        raise PolicyError(f"policy iteration needs a deterministic (S,) integer policy, got shape {old.shape}")
    S = mdp.n_states
    best = Q.max(axis=1)
    keep = Q[np.arange(S), old] >= best - t
    new = np.where(keep, old, new).astype(np.int64)
    n = int(np.count_nonzero(new != old))
    return PolicyImprovement(new, n > 0, n, Q)


def _scaled_tol(tol: float, V: np.ndarray) -> float:
    V = np.asarray(V, dtype=np.float64)
    scale = float(np.max(np.abs(V))) if V.size else 1.0
    return float(tol) * max(1.0, scale)
