"""Linear programming: the discounted problem as an LP, solved by SciPy's HiGHS.

Primal (Puterman 1994, Sec. 6.9; the LP pymdptoolbox's ``LP`` solves with cvxopt):

    minimize   sum_s alpha(s) V(s)
    subject to V(s) - gamma sum_s' P(s'|s,a) V(s') >= r(s, a)    for every non-terminal (s, a),
               V(s) = 0                                            for terminal s.

With ``alpha > 0`` on every non-terminal state its unique solution is ``V*``. The dual,

    maximize   sum_{s,a} r(s, a) x(s, a)
    subject to sum_a x(s', a) - gamma sum_{s,a} P(s'|s,a) x(s, a) = alpha(s'),   x >= 0,

has as solution the *discounted occupation measure* of an optimal policy started from
``alpha``: ``x(s, a) = sum_t gamma^t Pr(s_t = s, a_t = a)``; its total is ``1 / (1 - gamma)``
and its support is an optimal policy. HiGHS returns it as the marginals of the primal's
inequality rows. ``alpha`` is the model's initial distribution when it puts weight on every
non-terminal state (the default uniform one does), else uniform over them.

The dual simplex ends on a vertex, i.e. the exact value of one policy up to the rounding of
its basis solve, so the values match value iteration to about 1e-10. The result carries the
same certificate as the other solvers, ``||T V - V||_inf``, and its error bound. Only
``gamma < 1``: under ``gamma = 1`` the LP can be unbounded or degenerate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from bellmanrl.errors import ConfigError, ConvergenceError
from bellmanrl.mdp.model import TabularMDP
from bellmanrl.mdp.policy import greedy
from bellmanrl.planning import kernels
from bellmanrl.planning.result import SolverResult, optimality_residual, utility_view, value_error_bound
from bellmanrl.validation import Validated, positive_number

#: HiGHS methods :func:`linear_programming` accepts.
LP_METHODS = ("highs-ds", "highs-ipm", "highs")


@dataclass(frozen=True)
class LinearProgrammingConfig(Validated):
    """Settings of :func:`linear_programming`, validated on construction."""

    epsilon: float = 1e-6
    """``converged`` needs the error bound ``||T V - V|| / (1 - gamma)`` below this."""
    method: str = "highs-ds"
    """HiGHS algorithm: dual simplex (vertex, most accurate), interior point, or HiGHS's choice."""

    def __post_init__(self) -> None:
        need = self.need
        need(positive_number(self.epsilon), f"epsilon must be a positive number, got {self.epsilon!r}")
        need(self.method in LP_METHODS, f"LP method must be one of {', '.join(LP_METHODS)}; got {self.method!r}")


def lp_weights(mdp: TabularMDP) -> tuple[np.ndarray, str]:
    """The objective weights ``alpha``: the initial distribution if it covers every non-terminal state, else uniform."""
    open_ = ~mdp.terminal
    if np.all(mdp.initial[open_] > 0):
        return mdp.initial.copy(), "initial distribution"
    alpha = open_ / max(1, int(open_.sum()))
    return alpha.astype(np.float64), "uniform over non-terminal states (the initial distribution misses some)"


def linear_programming(mdp: TabularMDP, epsilon: float = 1e-6, method: str = "highs-ds") -> SolverResult:
    """Solve a discounted MDP by linear programming (HiGHS through :func:`scipy.optimize.linprog`).

    Returns
    -------
    SolverResult
        ``V`` (primal), ``Q`` its lookahead, ``policy`` greedy in ``Q``; ``extra["occupation"]``
        the ``(S, A)`` dual (discounted occupation measure from ``alpha``), ``extra["weights"]``
        which ``alpha`` was used, ``extra["objective"] = alpha . V``.

    Raises
    ------
    ConfigError
        For ``gamma = 1``.
    ConvergenceError
        When HiGHS reports the LP infeasible, unbounded or failed.
    """
    t0 = time.perf_counter()
    cfg = LinearProgrammingConfig(epsilon=epsilon, method=method)
    gamma = mdp.gamma
    if gamma >= 1.0:
        raise ConfigError("linear programming needs gamma < 1 (at gamma = 1 the LP may be unbounded); "
                          "use value-iteration or policy-iteration, or pass --gamma")
    S, A = mdp.n_states, mdp.n_actions
    open_rows = np.flatnonzero(np.repeat(~mdp.terminal, A))
    P = mdp.bellman_csr()[open_rows]  # rows (s, a) of non-terminal s; terminal columns already removed
    owner = sp.csr_matrix((np.ones(open_rows.size), (np.arange(open_rows.size), open_rows // A)), shape=(open_rows.size, S))
    A_ub = (gamma * P - owner).tocsr()  # -(V(s) - gamma P V) <= -r(s, a)
    b_ub = -mdp.r_sa.ravel()[open_rows]
    alpha, weights = lp_weights(mdp)
    bounds = [(0.0, 0.0) if t else (None, None) for t in mdp.terminal]
    from scipy.optimize import linprog  # here: scipy.optimize costs ~0.4 s to import, and only this solver needs it

    out = linprog(alpha, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method=cfg.method)
    if out.status != 0 or out.x is None:
        raise ConvergenceError(f"HiGHS did not solve the LP (status {out.status}): {out.message}")
    V = np.asarray(out.x, dtype=np.float64)
    V[mdp.terminal] = 0.0
    occupation = np.zeros(S * A)
    occupation[open_rows] = -np.asarray(out.ineqlin.marginals, dtype=np.float64)
    occupation = np.clip(occupation, 0.0, None).reshape(S, A)
    arr = kernels.effective_arrays(mdp)
    Q = kernels.q_values(arr, V, gamma)
    certificate = optimality_residual(Q, V)
    bound = value_error_bound(certificate, gamma)
    converged = bound <= cfg.epsilon
    reason = (f"HiGHS ({cfg.method}) optimal after {out.nit} iterations; ||T V - V|| = {certificate:.3g}, "
              f"so ||V - V*|| <= {bound:.3g}" + ("" if converged else f" > epsilon {cfg.epsilon:g}"))
    policy = greedy(Q, tol=1e-9 * max(1.0, float(np.max(np.abs(V))) if V.size else 1.0))
    V, Q = utility_view(mdp, V, Q)
    return SolverResult(
        V=V,
        Q=Q,
        policy=policy,
        iterations=int(out.nit),
        residuals=np.array([certificate]),
        converged=converged,
        stop_reason=reason,
        wall_time=time.perf_counter() - t0,
        algo=f"linear programming (HiGHS {cfg.method})",
        gamma=gamma,
        epsilon=cfg.epsilon,
        threshold=cfg.epsilon,
        residual=certificate,
        error_bound=bound,
        extra={"occupation": occupation.tolist(), "weights": weights, "objective": float(out.fun),
               "method": cfg.method},
    )
