"""Value iteration: repeat the optimality backup ``V <- max_a [r + gamma P V]`` until it stops moving.

Stopping rule (Puterman 1994, Theorem 6.3.1): for ``gamma < 1`` stop at the first ``k`` with
``||V_{k+1} - V_k||_inf < epsilon (1 - gamma) / (2 gamma)``; then ``V_{k+1}`` is within
``epsilon / 2`` of ``V*`` and its greedy policy is ``epsilon``-optimal. The returned result
also carries the certificate ``||T V - V||_inf`` of the returned V, computed by one more
backup. No span or policy-stability shortcut is used.

``gamma = 1`` (episodic problems): there is no contraction, so the rule is
``||V_{k+1} - V_k||_inf < epsilon``, after which the greedy policy is evaluated exactly and the
gap between its value and V is reported (``extra["policy_gap"]``). When values keep growing
(some policy collects reward forever without terminating) the solver notices it, stops and
says so (``converged=False``) instead of looping until the budget is spent.

Utility convention (a model with ``terminal_values``): the sweeps start from ``V_0 = 0``
everywhere and the first one is :meth:`~bellmanrl.mdp.TabularMDP.first_backup`, which sets the
terminal states to their utilities, so ``history[k]`` is Russell & Norvig's ``U_k``; returned
values and history show the terminal states at their utilities.

Two sweeps: ``"jacobi"`` (synchronous, two arrays) and ``"gauss-seidel"`` (in place, state
index order; the in-place operator is also a gamma-contraction with fixed point ``V*``, so the
same rule holds).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bellmanrl.errors import ImproperPolicyError
from bellmanrl.mdp.model import TabularMDP
from bellmanrl.mdp.policy import greedy
from bellmanrl.planning import kernels
from bellmanrl.planning.evaluation import (
    DIRECT_MAX_STATES,
    never_terminating,
    policy_arrays,
    solve_policy_system,
    start_values,
)
from bellmanrl.planning.result import (
    SolverResult,
    optimality_residual,
    utility_view,
    value_error_bound,
    vi_threshold,
)
from bellmanrl.validation import Validated, positive_number

VI_METHODS = ("jacobi", "gauss-seidel")
#: Sweep budget under gamma = 1 when none is given.
EPISODIC_MAX_SWEEPS = 100_000
#: Under gamma = 1, how often (in sweeps) to look for values that grow without bound.
DIVERGENCE_CHECK_EVERY = 500


@dataclass(frozen=True)
class ValueIterationConfig(Validated):
    """Settings of :func:`value_iteration`, validated on construction."""

    epsilon: float = 1e-6
    """Accuracy asked for: the greedy policy of the result is epsilon-optimal (gamma < 1)."""
    max_iter: int | None = None
    """Sweep budget; default: the a-priori bound gamma^k r_1 < threshold (gamma < 1), else 100,000."""
    method: str = "jacobi"
    """"jacobi" (two arrays) or "gauss-seidel" (in place)."""

    def __post_init__(self) -> None:
        need = self.need
        need(positive_number(self.epsilon), f"epsilon must be a positive number, got {self.epsilon!r}")
        need(self.max_iter is None or int(self.max_iter) >= 1, f"max_iter must be at least 1, got {self.max_iter}")
        need(self.method in VI_METHODS,
             f"value iteration method must be one of {', '.join(VI_METHODS)}; got {self.method!r}")


def sweeps_needed(first_residual: float, threshold: float, gamma: float) -> int:
    """Sweeps after which the residual, shrinking at least by gamma per sweep, is below threshold."""
    if first_residual < threshold:
        return 1
    if gamma <= 0.0:
        return 1
    return int(math.ceil(math.log(threshold / first_residual) / math.log(gamma))) + 2


def value_iteration(
    mdp: TabularMDP,
    epsilon: float = 1e-6,
    max_iter: int | None = None,
    method: str = "jacobi",
    V0: np.ndarray | None = None,
    return_history: bool = False,
    callback: Callable[[int, float], None] | None = None,
) -> SolverResult:
    """Solve an MDP by value iteration with the epsilon-optimality stopping rule.

    Parameters
    ----------
    mdp : TabularMDP
    epsilon : float
        Accuracy: stop when ``||V_{k+1} - V_k|| < epsilon (1 - gamma) / (2 gamma)`` (``epsilon``
        itself when gamma = 1).
    max_iter : int, optional
        Sweep budget (see :class:`ValueIterationConfig`). Spending it gives ``converged=False``.
    method : {"jacobi", "gauss-seidel"}
    V0 : array_like, optional
        Start values (default zeros).
    return_history : bool
        Keep ``V_0, ..., V_k`` in ``result.history``.
    callback : callable, optional
        Called as ``callback(iteration, residual)`` after each sweep (progress reports).

    Returns
    -------
    SolverResult
        ``V = V_{k+1}``, ``Q`` its lookahead, ``policy`` greedy in ``Q`` (lowest index on ties),
        ``residuals[k] = ||V_{k+1} - V_k||_inf``, ``residual = ||T V - V||_inf`` of the returned V.
    """
    t0 = time.perf_counter()
    cfg = ValueIterationConfig(epsilon=epsilon, max_iter=max_iter, method=method)
    gamma = mdp.gamma
    thr = vi_threshold(cfg.epsilon, gamma)
    arr = kernels.effective_arrays(mdp)
    V = start_values(mdp, V0)
    history = [V.copy()] if return_history else None
    buf = np.empty_like(V)
    residuals: list[float] = []
    budget = cfg.max_iter
    converged, reason = False, ""
    k = 0
    if mdp.terminal_values is not None and V0 is None:
        # Russell & Norvig's U_1 = T(0): terminals take their utilities (held from then on
        # through the folded rewards), the rest the best immediate reward.
        first = mdp.first_backup()
        k, delta = 1, float(np.max(np.abs(first))) if first.size else 0.0
        residuals.append(delta)
        if callback is not None:
            callback(k, delta)
        if history is not None:
            history.append(first.copy())
        V = first.copy()
        V[mdp.terminal] = 0.0
    while True:
        if cfg.method == "jacobi":
            delta = kernels.optimality_sweep(arr, V, gamma, buf)
            V, buf = buf, V
        else:
            delta = kernels.gauss_seidel_optimality(arr, V, gamma)
        k += 1
        residuals.append(delta)
        if callback is not None:
            callback(k, delta)
        if history is not None:
            history.append(mdp.values_with_terminals(V))
        if budget is None:
            budget = sweeps_needed(delta, thr, gamma) if gamma < 1.0 else EPISODIC_MAX_SWEEPS
        if delta < thr:
            converged = True
            reason = f"||V_k+1 - V_k|| = {delta:.3g} < {thr:.3g} after {k} sweeps"
            break
        if not np.isfinite(delta):
            reason = f"values became non-finite after {k} sweeps"
            break
        if gamma >= 1.0 and k % DIVERGENCE_CHECK_EVERY == 0:
            diverging = _diverging(mdp, arr, V, residuals)
            if diverging:
                reason = diverging
                break
        if k >= budget:
            reason = f"sweep budget max_iter={budget} spent; last change {delta:.3g} >= {thr:.3g}"
            break

    return optimality_result(mdp, arr, V, t0=t0, algo=f"value iteration ({cfg.method})", epsilon=cfg.epsilon,
                             threshold=thr, iterations=k, residuals=residuals, converged=converged, reason=reason,
                             extra={"method": cfg.method}, history=history)


def optimality_result(mdp: TabularMDP, arr: kernels.CSRArrays, V: np.ndarray, *, t0: float, algo: str,
                      epsilon: float, threshold: float, iterations: int, residuals: list[float], converged: bool,
                      reason: str, extra: dict, history: list[np.ndarray] | None = None) -> SolverResult:
    """The result of an optimality solver (value iteration, modified PI) that stopped at ``V``.

    Adds ``V``'s lookahead ``Q``, its greedy policy (ties within ``1e-12 max(1, |V|_inf)``), the
    certificate ``||T V - V||_inf`` from one more backup and, under gamma = 1 after convergence,
    the exact evaluation of the greedy policy (:func:`_check_episodic`).
    """
    gamma = mdp.gamma
    Q = kernels.q_values(arr, V, gamma)
    certificate = optimality_residual(Q, V)
    policy = greedy(Q, tol=1e-12 * max(1.0, float(np.max(np.abs(V))) if V.size else 1.0))
    if gamma >= 1.0 and converged:
        converged, reason = _check_episodic(mdp, policy, V, converged, reason, extra)
    V, Q = utility_view(mdp, V, Q)
    return SolverResult(
        V=V,
        Q=Q,
        policy=policy,
        iterations=iterations,
        residuals=np.asarray(residuals),
        converged=converged,
        stop_reason=reason,
        wall_time=time.perf_counter() - t0,
        history=history,
        algo=algo,
        gamma=gamma,
        epsilon=epsilon,
        threshold=threshold,
        residual=certificate,
        error_bound=value_error_bound(certificate, gamma),
        extra=extra,
    )


def _diverging(mdp: TabularMDP, arr: kernels.CSRArrays, V: np.ndarray, residuals: list[float]) -> str:
    """Under gamma = 1: a non-empty message when values grow because a policy loops with reward."""
    w = DIVERGENCE_CHECK_EVERY
    if len(residuals) < 2 * w or residuals[-1] < 0.5 * residuals[-w]:
        return ""  # still shrinking
    Q = kernels.q_values(arr, V, mdp.gamma)
    pol = policy_arrays(mdp, greedy(Q))
    loop = never_terminating(pol) & (np.abs(pol.reward) > 0)
    if not loop.any():
        return ""
    s = int(np.flatnonzero(loop)[0])
    return (
        f"values keep growing after {len(residuals)} sweeps (change {residuals[-1]:.3g} per sweep): under gamma = 1 "
        f"the greedy policy never terminates from state {s} ({mdp.state_labels[s]}) and collects reward "
        f"{pol.reward[s]:g} there, so the optimal values are unbounded; use gamma < 1"
    )


def _check_episodic(mdp: TabularMDP, policy: np.ndarray, V: np.ndarray, converged: bool, reason: str,
                    extra: dict) -> tuple[bool, str]:
    """Under gamma = 1, evaluate the greedy policy exactly and say what was certified.

    Without a contraction, ``||V_k+1 - V_k|| < epsilon`` bounds nothing about ``||V - V*||``
    (the printed error bound is inf). What can be certified is about the greedy policy pi:
    it is proper (reaches a terminal state from everywhere), its exact value ``V_pi`` is a
    lower bound on ``V*``, and ``||T V_pi - V_pi||`` says whether ``V_pi`` is itself a fixed
    point of the optimality operator. ``extra`` gets ``policy_gap`` (``||V_pi - V||``),
    ``policy_residual`` and ``certified`` (the sentence).
    """
    extra["error_bound_note"] = "gamma = 1: ||V_k+1 - V_k|| < epsilon gives no bound on ||V - V*||"
    if mdp.n_states > 10 * DIRECT_MAX_STATES:
        extra["policy_gap"] = None
        extra["certified"] = "only the sweep change; greedy policy not evaluated (model too large)"
        return converged, reason + "; gamma = 1: no error bound, greedy policy not evaluated (model too large)"
    try:
        V_pi, _ = solve_policy_system(mdp, policy_arrays(mdp, policy), method="direct")
    except ImproperPolicyError as exc:
        return False, reason + f"; but its greedy policy is improper: {exc}"
    gap = float(np.max(np.abs(V_pi - V))) if V.size else 0.0
    arr = kernels.effective_arrays(mdp)
    pol_residual = optimality_residual(kernels.q_values(arr, V_pi, mdp.gamma), V_pi)
    extra["policy_gap"] = gap
    extra["policy_residual"] = pol_residual
    extra["certified"] = (f"the greedy policy is proper and its exact value V_pi <= V* is within {gap:.3g} of V; "
                          f"||T V_pi - V_pi|| = {pol_residual:.3g}")
    return converged, reason + f"; gamma = 1, no error bound: greedy policy evaluated exactly, ||V_pi - V|| = {gap:.3g}"
