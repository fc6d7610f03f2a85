"""Modified policy iteration: greedy improvement, then only ``m`` evaluation sweeps.

Each outer iteration (Puterman 1994, section 6.5) takes ``u = T v_n`` with its greedy policy
``pi``; stops when ``||u - v_n||_inf < epsilon (1 - gamma) / (2 gamma)`` (the value-iteration
rule, so the same epsilon-optimality guarantee holds); else sets ``v_{n+1} = T_pi^m u``.
``m = 0`` is value iteration, ``m -> infinity`` policy iteration. Under ``gamma = 1`` the rule is
``||u - v_n|| < epsilon``, as for value iteration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bellmanrl.mdp.model import TabularMDP
from bellmanrl.mdp.policy import greedy
from bellmanrl.planning import kernels
from bellmanrl.planning.evaluation import start_values
from bellmanrl.planning.result import SolverResult, vi_threshold
from bellmanrl.planning.value_iteration import EPISODIC_MAX_SWEEPS, optimality_result, sweeps_needed
from bellmanrl.validation import Validated, positive_number, whole_number


@dataclass(frozen=True)
class ModifiedPolicyIterationConfig(Validated):
    """Settings of :func:`modified_policy_iteration`, validated on construction."""

    m: int = 10
    """Partial-evaluation sweeps with the greedy policy after each improvement (0 = value iteration)."""
    epsilon: float = 1e-6
    """Accuracy asked for, as in value iteration."""
    max_iter: int | None = None
    """Outer-iteration budget; default: value iteration's a-priori bound (an upper bound for MPI too)."""

    def __post_init__(self) -> None:
        need = self.need
        need(whole_number(self.m) and self.m >= 0,
             f"m (partial evaluation sweeps) must be an integer >= 0, got {self.m!r}")
        need(positive_number(self.epsilon), f"epsilon must be a positive number, got {self.epsilon!r}")
        need(self.max_iter is None or int(self.max_iter) >= 1, f"max_iter must be at least 1, got {self.max_iter}")


def modified_policy_iteration(
    mdp: TabularMDP,
    m: int = 10,
    epsilon: float = 1e-6,
    max_iter: int | None = None,
    V0: np.ndarray | None = None,
    callback: Callable[[int, float], None] | None = None,
) -> SolverResult:
    """Solve an MDP by modified policy iteration.

    ``callback(n, residual)``, when given, is called after each improvement (progress reports).

    Returns
    -------
    SolverResult
        ``V = T v_n`` at the stop, ``residuals[n] = ||T v_n - v_n||_inf``, ``extra["sweeps"]``
        the total number of backups, ``residual = ||T V - V||_inf`` of the returned V.
    """
    t0 = time.perf_counter()
    cfg = ModifiedPolicyIterationConfig(m=int(m) if isinstance(m, (int, np.integer)) and not isinstance(m, bool) else m,
                                        epsilon=epsilon, max_iter=max_iter)
    gamma = mdp.gamma
    thr = vi_threshold(cfg.epsilon, gamma)
    arr = kernels.effective_arrays(mdp)
    v = start_values(mdp, V0)
    residuals: list[float] = []
    budget = cfg.max_iter
    sweeps, n = 0, 0
    converged, reason = False, ""
    buf = np.empty_like(v)
    while True:
        Q = kernels.q_values(arr, v, gamma)
        u = Q.max(axis=1)
        delta = float(np.max(np.abs(u - v))) if v.size else 0.0
        sweeps += 1
        n += 1
        residuals.append(delta)
        if callback is not None:
            callback(n, delta)
        if budget is None:
            budget = sweeps_needed(delta, thr, gamma) if gamma < 1.0 else max(1, EPISODIC_MAX_SWEEPS // (cfg.m + 1))
        if delta < thr:
            converged = True
            reason = f"||T v - v|| = {delta:.3g} < {thr:.3g} after {n} improvements ({sweeps} sweeps)"
            v = u
            break
        if not np.isfinite(delta):
            reason = f"values became non-finite after {n} improvements"
            v = u
            break
        if n >= budget:
            reason = f"budget max_iter={budget} spent; last change {delta:.3g} >= {thr:.3g}"
            v = u
            break
        pol = kernels.deterministic_policy_arrays(arr, greedy(Q))
        v = u
        for _ in range(cfg.m):
            kernels.expectation_sweep(pol, v, gamma, buf)
            v, buf = buf, v
        sweeps += cfg.m
        buf = np.empty_like(v) if buf is v else buf

    return optimality_result(mdp, arr, v, t0=t0, algo=f"modified policy iteration (m={cfg.m})", epsilon=cfg.epsilon,
                             threshold=thr, iterations=n, residuals=residuals, converged=converged, reason=reason,
                             extra={"m": cfg.m, "sweeps": sweeps})
