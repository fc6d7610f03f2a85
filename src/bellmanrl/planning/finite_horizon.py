"""Finite horizon: backward induction over N stages, one action per stage and state.

With ``N`` decisions left the problem is not stationary: the best action depends on how many
stages remain. Backward induction (Puterman 1994, Sec. 4.5) starts from the values ``h`` of
the end of the horizon and steps back one stage at a time,

    V_N = h,    Q_t(s, a) = r(s, a) + gamma sum_s' P(s'|s,a) V_{t+1}(s'),
    V_t(s) = max_a Q_t(s, a),    pi_t(s) = argmax_a Q_t(s, a)    (t = N-1, ..., 0).

It is exact after ``N`` backups: nothing to converge, so ``converged`` is always true and
``residual`` is 0. Stages are numbered as pymdptoolbox's ``FiniteHorizon`` numbers them:
``stage_values[t]`` is ``V_t`` (``N - t`` decisions to go, ``stage_values[N] = h``) and
``stage_policies[t]`` the decision rule of stage ``t``. ``V`` and ``policy`` of the result are
stage 0's. Terminal states keep value 0 at every stage (their ``h`` is ignored); under the
utility convention they hold their fixed utilities. Ties go to the lowest action index.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from bellmanrl.resources import check_memory

from bellmanrl.errors import ConfigError
from bellmanrl.mdp.model import TabularMDP
from bellmanrl.mdp.policy import greedy
from bellmanrl.planning import kernels
from bellmanrl.planning.result import SolverResult, utility_view
from bellmanrl.validation import Validated, whole_number


@dataclass(frozen=True)
class FiniteHorizonConfig(Validated):
    """Settings of :func:`finite_horizon`, validated on construction."""

    horizon: int
    """Number of decision stages N (at least 1)."""

    def __post_init__(self) -> None:
        need = self.need
        need(whole_number(self.horizon) and self.horizon >= 1,
             f"the horizon must be an integer >= 1, got {self.horizon!r}")


def final_values(mdp: TabularMDP, h: Any) -> np.ndarray:
    """The values ``V_N`` at the end of the horizon: zeros, or ``h`` validated (terminal states set to 0)."""
    if h is None:
        return np.zeros(mdp.n_states)
    try:
        v = np.array(h, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ConfigError(f"terminal reward h must be numbers, one per state; got {h!r}") from None
    if v.shape != (mdp.n_states,):
        raise ConfigError(f"terminal reward h has {v.size} entries, expected one per state ({mdp.n_states})")
    if not np.all(np.isfinite(v)):
        raise ConfigError("terminal reward h must be finite")
    v[mdp.terminal] = 0.0
    return v


def finite_horizon(mdp: TabularMDP, horizon: int, h: Any = None) -> SolverResult:
    """Solve ``mdp`` over ``horizon`` stages by backward induction.

    Parameters
    ----------
    mdp : TabularMDP
    horizon : int
        Number of decisions N.
    h : array_like, optional
        Values at the end of the horizon (pymdptoolbox's terminal reward ``h``), default zeros.

    Returns
    -------
    SolverResult
        ``V``, ``Q`` and ``policy`` of stage 0; ``stage_values`` ``(N + 1, S)``,
        ``stage_policies`` ``(N, S)``; ``iterations = N``; ``history`` the values by number of
        stages to go (``history[k] = V_{N-k}``), so ``--show-k`` shows the k-stage values.
    """
    t0 = time.perf_counter()
    cfg = FiniteHorizonConfig(horizon=int(horizon) if isinstance(horizon, (int, np.integer)) else horizon)
    N, S = cfg.horizon, mdp.n_states
    check_memory(16.0 * (N + 1) * S, f"a {N}-stage horizon over {S} states (values and policies of every stage)")
    arr = kernels.effective_arrays(mdp)
    values = np.empty((N + 1, S))
    policies = np.empty((N, S), dtype=np.int64)
    values[N] = final_values(mdp, h)
    Q = np.zeros((S, mdp.n_actions))
    for t in range(N - 1, -1, -1):
        Q = kernels.q_values(arr, values[t + 1], mdp.gamma)
        scale = float(np.max(np.abs(Q))) if Q.size else 1.0
        policies[t] = greedy(Q, tol=1e-12 * max(1.0, scale))
        values[t] = Q.max(axis=1)
    values = np.array([mdp.values_with_terminals(v) for v in values])
    _, Q = utility_view(mdp, values[0], Q)
    return SolverResult(
        V=values[0],
        Q=Q,
        policy=policies[0],
        iterations=N,
        residuals=np.zeros(N),
        converged=True,
        stop_reason=f"backward induction over {N} stages (exact)",
        wall_time=time.perf_counter() - t0,
        history=[values[N - k] for k in range(N + 1)],
        algo="finite horizon (backward induction)",
        gamma=mdp.gamma,
        residual=0.0,
        error_bound=0.0,
        extra={"horizon": N},
        stage_values=values,
        stage_policies=policies,
    )
