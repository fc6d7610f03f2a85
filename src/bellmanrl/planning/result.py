"""What every planning solver returns, and the stopping bounds they share.

A :class:`SolverResult` carries the values, the greedy Q and policy, the residual of every
iteration and an honest verdict: ``converged`` is true only when the promised accuracy was
certified, and ``stop_reason`` says in words why the solver stopped.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def vi_threshold(epsilon: float, gamma: float) -> float:
    """Residual below which value iteration stops: ``epsilon (1 - gamma) / (2 gamma)``.

    If ``||V_{k+1} - V_k||_inf`` is below it, ``V_{k+1}`` is within ``epsilon / 2`` of ``V*``
    and its greedy policy is ``epsilon``-optimal (Puterman 1994, Theorem 6.3.1). For
    ``gamma = 1`` there is no contraction to lean on and the threshold is ``epsilon`` itself
    (see :func:`bellmanrl.planning.value_iteration`); for ``gamma = 0`` one backup is exact.
    """
    if gamma >= 1.0:
        return float(epsilon)
    if gamma <= 0.0:
        return float("inf")
    return float(epsilon) * (1.0 - gamma) / (2.0 * gamma)


def optimality_residual(Q: np.ndarray, V: np.ndarray) -> float:
    """``||T V - V||_inf = max_s |max_a Q(s, a) - V(s)|`` for ``Q`` the lookahead of ``V`` (0 for no states)."""
    return float(np.max(np.abs(Q.max(axis=1) - V))) if V.size else 0.0


def value_error_bound(residual: float, gamma: float) -> float:
    """Bound on ``||V - V*||_inf`` from the Bellman residual ``||T V - V||_inf`` of V.

    ``||V - V*|| <= ||T V - V|| / (1 - gamma)`` because T is a gamma-contraction; infinite
    (no bound) for ``gamma = 1``.
    """
    if gamma >= 1.0:
        return float("inf")
    return float(residual) / (1.0 - gamma)


def greedy_loss_bound(residual: float, gamma: float) -> float:
    """Bound on ``||V* - V_pi||_inf`` for the policy pi greedy with respect to V.

    ``2 gamma ||T V - V|| / (1 - gamma)`` (Williams & Baird 1993); infinite for ``gamma = 1``.
    """
    if gamma >= 1.0:
        return float("inf")
    return 2.0 * gamma * float(residual) / (1.0 - gamma)


def utility_view(mdp: Any, V: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(V, Q)`` as the utility convention writes them: terminal states at their fixed values.

    The solvers compute with terminal states at 0 (their utilities folded into the incoming
    rewards, see :class:`~bellmanrl.mdp.TabularMDP`); a model without ``terminal_values``
    gets its arrays back unchanged.
    """
    if getattr(mdp, "terminal_values", None) is None:
        return V, Q
    V = mdp.values_with_terminals(V)
    Q = np.array(Q, dtype=np.float64, copy=True)
    Q[mdp.terminal] = V[mdp.terminal, None]
    return V, Q


@dataclass
class SolverResult:
    """The outcome of a planning solver.

    Attributes
    ----------
    V : numpy.ndarray
        ``(S,)`` state values in the model's state order.
    Q : numpy.ndarray
        ``(S, A)`` one-step lookahead values ``Q(s, a) = r(s, a) + gamma E[V(s')]`` of ``V``.
    policy : numpy.ndarray
        ``(S,)`` actions: the greedy policy of ``Q`` (lowest index on ties) for the optimality
        solvers and policy iteration's final policy; for evaluation, the evaluated policy when
        it is deterministic, else greedy in ``Q`` (see ``evaluated_policy``).
    iterations : int
        Outer iterations done (sweeps for value iteration and evaluation, policy changes
        plus one for policy iteration).
    residuals : numpy.ndarray
        Per iteration: ``||V_{k+1} - V_k||_inf`` (value iteration, evaluation, modified policy
        iteration) or the Bellman optimality residual of ``V_pi`` (policy iteration).
    converged : bool
        True only when the requested accuracy was reached and checked.
    stop_reason : str
        Why the solver stopped, in words.
    wall_time : float
        Seconds spent in the solver.
    history : list of numpy.ndarray or None
        ``V_0, V_1, ..., V_k`` when asked for (``return_history=True``).
    algo : str
        Which solver produced it.
    gamma : float
        The discount used.
    epsilon : float or None
        The accuracy asked for (``theta`` for evaluation).
    threshold : float or None
        The residual the stopping rule compared against.
    residual : float
        The final certificate: ``||T V - V||_inf`` for the optimality solvers (T the Bellman
        optimality operator), ``||T_pi V - V||_inf`` for evaluation, computed on the returned V.
    error_bound : float
        Bound on ``||V - V*||_inf`` (``||V - V_pi||`` for evaluation) implied by ``residual``;
        ``inf`` when gamma = 1.
    extra : dict
        Solver-specific figures (linear-solver iterations, evaluation sweeps, ...).
    stage_values, stage_policies : numpy.ndarray or None
        Finite horizon only: ``(N + 1, S)`` values and ``(N, S)`` actions per stage; ``to_dict``
        then gives them as ``V`` and ``policy``.
    gain, bias : float and numpy.ndarray, or None
        Average-reward solvers only: the optimal long-run reward per step and the relative
        values ``h`` of ``g + h(s) = max_a [r(s, a) + sum_s' P(s'|s,a) h(s')]`` (``bias`` is
        ``V`` as well).
    """

    V: np.ndarray
    Q: np.ndarray
    policy: np.ndarray
    iterations: int
    residuals: np.ndarray
    converged: bool
    stop_reason: str
    wall_time: float
    history: list[np.ndarray] | None = None
    algo: str = ""
    gamma: float = 1.0
    epsilon: float | None = None
    threshold: float | None = None
    residual: float = float("nan")
    error_bound: float = float("inf")
    evaluated_policy: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    stage_values: np.ndarray | None = None
    stage_policies: np.ndarray | None = None
    gain: float | None = None
    bias: np.ndarray | None = None

    def summary(self) -> str:
        """One line: algorithm, iterations, final residual, verdict."""
        verdict = "converged" if self.converged else "NOT converged"
        return (
            f"{self.algo}: {verdict} after {self.iterations} iterations "
            f"(residual {self.residual:.3g}, {self.wall_time:.3f} s): {self.stop_reason}"
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``--json`` (NumPy arrays left for the JSON printer to convert)."""
        return {
            "algo": self.algo,
            "V": self.V,
            "Q": self.Q,
            "policy": self.policy,
            "iterations": int(self.iterations),
            "converged": bool(self.converged),
            "stop_reason": self.stop_reason,
            "residual": float(self.residual),
            "residuals": self.residuals,
            "threshold": self.threshold,
            "epsilon": self.epsilon,
            "error_bound": self.error_bound,
            "gamma": self.gamma,
            "wall_time": self.wall_time,
            **{k: v for k, v in self.extra.items() if np.isscalar(v) or isinstance(v, (list, str))},
            **self._criterion_keys(),
        }

    def _criterion_keys(self) -> dict[str, Any]:
        """The keys the finite-horizon and average-reward criteria add (or replace)."""
        out: dict[str, Any] = {}
        if self.stage_values is not None:
            out.update(V=self.stage_values, policy=self.stage_policies, V0=self.V, policy0=self.policy)
        if self.gain is not None:
            out.update(gain=float(self.gain), bias=self.bias)
        return out


def solver_result(V: np.ndarray, Q: np.ndarray, policy: np.ndarray, iterations: int, residuals: Any,
                  converged: bool, stop_reason: str, t0: float, **fields: Any) -> SolverResult:
    """A :class:`SolverResult` for a solver that started at ``time.perf_counter()`` ``t0``.

    The one place the solvers' common fields are filled: ``residuals`` becomes an array and the
    wall time is measured now; ``fields`` are the remaining :class:`SolverResult` attributes.
    """
    return SolverResult(V=V, Q=Q, policy=policy, iterations=iterations, residuals=np.asarray(residuals),
                        converged=converged, stop_reason=stop_reason, wall_time=time.perf_counter() - t0,
                        **fields)
