"""The Bellman backups as small pure functions of dense arrays.

These are the equations of the lecture written once, for hand-checkable tests and for
readers; the solvers run the same arithmetic through the compiled CSR kernels of
:mod:`bellmanrl.planning.kernels` (the tests check that both agree).
"""

from __future__ import annotations

import numpy as np


def q_backup(P: np.ndarray, R: np.ndarray, V: np.ndarray, gamma: float) -> np.ndarray:
    """``Q(s, a) = sum_s' P(s'|s,a) [R(s,a,s') + gamma V(s')]`` (Sutton & Barto eq. 4.6).

    Parameters
    ----------
    P : (S, A, S) array
        Transition probabilities.
    R : (S, A, S) array
        Reward of each transition.
    V : (S,) array
        Values of the successor states.
    gamma : float
        Discount.
    """
    P = np.asarray(P, dtype=np.float64)
    return np.einsum("sat,sat->sa", P, np.asarray(R, dtype=np.float64)) + gamma * P @ np.asarray(V, dtype=np.float64)


def expectation_backup(Q: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """``v(s) = sum_a pi(a|s) Q(s, a)``: the policy-evaluation backup (Sutton & Barto eq. 4.5)."""
    return np.einsum("sa,sa->s", np.asarray(pi, dtype=np.float64), np.asarray(Q, dtype=np.float64))


def optimality_backup(Q: np.ndarray) -> np.ndarray:
    """``v(s) = max_a Q(s, a)``: the value-iteration backup (Sutton & Barto eq. 4.10)."""
    return np.asarray(Q, dtype=np.float64).max(axis=1)


def bellman_residual(V_new: np.ndarray, V: np.ndarray) -> float:
    """``||V_new - V||_inf``, the quantity every stopping rule of the package compares."""
    return float(np.max(np.abs(np.asarray(V_new) - np.asarray(V)))) if np.size(V) else 0.0
