"""Seeded random sparse MDPs, the test and benchmark models of the planning solvers."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from bellmanrl.mdp.model import TabularMDP


def random_sparse_mdp(
    n_states: int,
    n_actions: int = 4,
    n_successors: int = 4,
    gamma: float = 0.99,
    seed: int = 0,
    reward_scale: float = 1.0,
) -> TabularMDP:
    """A random MDP with ``n_successors`` successors per ``(s, a)``, drawn from one seeded generator.

    Successors are uniform over the states (with replacement: a repeated successor is merged),
    probabilities are normalized uniform draws (never zero), rewards ``r(s, a)`` are uniform in
    ``[0, reward_scale)``. No terminal states. Built directly as CSR, so a million states take
    a few seconds and about 1 GiB.
    """
    rng = np.random.default_rng(seed)
    S, A, k = int(n_states), int(n_actions), int(n_successors)
    cols = rng.integers(0, S, size=(S * A, k), dtype=np.int64)
    p = rng.random((S * A, k)) + 1e-3
    p /= p.sum(axis=1, keepdims=True)
    R = rng.random((S, A)) * reward_scale
    indptr = np.arange(0, S * A * k + 1, k, dtype=np.int64)
    P = sp.csr_matrix((p.ravel(), cols.ravel().astype(np.int32), indptr), shape=(S * A, S))
    return TabularMDP(P, R, gamma, name=f"random(S={S}, A={A}, k={k}, seed={seed})")
