"""Policy iteration: evaluate the policy exactly, improve it greedily, until it is stable.

Howard's algorithm (Sutton & Barto, section 4.3). Evaluation solves ``(I - gamma P_pi) v = r_pi``
by sparse LU on small models and on large ones by a Krylov solve warm-started from the previous
values (``evaluation="auto"``): deflated Richardson steps, GMRES where the policy's chain mixes
too slowly for them (:mod:`bellmanrl.planning.krylov`); each solve is checked in the sup norm.
While the policy still changes, a Krylov solve stops at 0.3% of the last Bellman residual (inexact
policy iteration: early policies need no exact values); once the policy is stable it is solved
to the certificate's accuracy.
Improvement runs as one compiled pass over the model (:func:`kernels.improve`). It keeps an action
unless another is better by more than a tolerance tied to the evaluation accuracy, so the loop
ends on a stable policy (it cannot cycle on ties or on solver noise).

Certificate: when the policy is stable, ``||T V - V||_inf`` of its values is at most the linear
solve's residual plus the tie tolerance; ``converged`` is set only when it is below value
iteration's threshold ``epsilon (1 - gamma) / (2 gamma)``, so the same epsilon-optimality
guarantee holds (the solve is tightened if needed). This is the library's large-model solver:
on a random 1,000,000-state model it needs a handful of improvements.

Under ``gamma = 1`` policy iteration needs a proper start policy (one that terminates from
every state that can terminate): the default start is a shortest-path-to-terminal policy.
Evaluating an improper policy with reward on its loop raises
:class:`~bellmanrl.errors.ImproperPolicyError` inside; the solver stops and reports it.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp

from bellmanrl.errors import ConvergenceError, ImproperPolicyError, PolicyError
from bellmanrl.mdp.model import TabularMDP
from bellmanrl.mdp.policy import greedy
from bellmanrl.planning import kernels, krylov
from bellmanrl.planning.evaluation import policy_arrays, solve_policy_system
from bellmanrl.planning.result import (
    SolverResult,
    optimality_residual,
    solver_result,
    utility_view,
    value_error_bound,
    vi_threshold,
)
from bellmanrl.validation import Validated, positive_number

EVALUATIONS = ("auto", "direct", "krylov")
#: While the policy changes, a Krylov solve stops at this fraction of the last Bellman residual.
#: Counted on random 1,000,000-state models (seeds 0, 1, 2), 0.003 against 0.01: 8, 9, 9
#: improvement passes against 10 each, GMRES products 91, 99, 92 against 93, 96, 92 (a pass
#: costs about five products); 0.001 and 0.03 did worse. At 10,000 states 0.01 needs fewer.
#: Recounted with Richardson evaluation (same seeds): 8, 9, 9 passes and 71, 75, 73 products
#: against 10 passes and 68, 68, 66 products at 0.01, the same cost within 5%; kept.
INEXACT_FACTOR = 3e-3
#: An inexact solve asked for less than this many times the final tolerance is solved to the final
#: tolerance: the difference costs a few products (a factor 10 is about four Richardson steps on a
#: random model), while stopping short leaves a stable policy uncertified and costs one more
#: improvement pass (about five products) and solve. On the random 1,000,000-state model of
#: seed 0 it saves the ninth evaluation.
TIGHTEN_WITHIN = 10.0


@dataclass(frozen=True)
class PolicyIterationConfig(Validated):
    """Settings of :func:`policy_iteration`, validated on construction."""

    epsilon: float = 1e-6
    """Accuracy asked for: the final values satisfy value iteration's epsilon-optimality test."""
    max_iter: int = 1000
    """Budget of improvement steps."""
    evaluation: str = "auto"
    """"direct" (sparse LU), "krylov" (Richardson, GMRES where slow) or "auto" (LU up to 2,000 states)."""

    def __post_init__(self) -> None:
        need = self.need
        need(positive_number(self.epsilon), f"epsilon must be a positive number, got {self.epsilon!r}")
        need(int(self.max_iter) >= 1, f"max_iter must be at least 1, got {self.max_iter}")
        need(self.evaluation in EVALUATIONS,
             f"evaluation must be one of {', '.join(EVALUATIONS)}; got {self.evaluation!r}")


def proper_start_policy(mdp: TabularMDP) -> np.ndarray:
    """A policy that reaches a terminal state from every state that can reach one.

    Breadth-first from the terminal states backwards: a state first reached at distance ``d``
    takes the lowest-index action with a successor at distance ``d - 1``, so every step has a
    positive probability of getting closer. States that cannot terminate take the action with
    the largest immediate reward.
    """
    S, A = mdp.n_states, mdp.n_actions
    policy = greedy(mdp.r_sa)
    reached = mdp.terminal.copy()
    if not reached.any():
        return policy
    hits = sp.csr_matrix((np.ones(mdp.P_csr.nnz), mdp.P_csr.indices, mdp.P_csr.indptr), shape=mdp.P_csr.shape)
    while True:
        rows = (hits @ reached.astype(np.float64)).reshape(S, A) > 0
        new = (~reached) & rows.any(axis=1)
        if not new.any():
            break
        policy[new] = np.argmax(rows[new], axis=1)
        reached |= new
    return policy


def policy_iteration(
    mdp: TabularMDP,
    policy0: np.ndarray | None = None,
    epsilon: float = 1e-6,
    max_iter: int = 1000,
    evaluation: str = "auto",
    return_history: bool = False,
    callback: Callable[[int, float], None] | None = None,
) -> SolverResult:
    """Solve an MDP by policy iteration.

    Parameters
    ----------
    mdp : TabularMDP
    policy0 : array_like of int, optional
        Start policy; default greedy in ``r(s, a)`` (gamma < 1) or :func:`proper_start_policy`
        (gamma = 1).
    epsilon : float
        Accuracy of the final values, in value iteration's sense.
    max_iter : int
        Budget of improvement steps.
    evaluation : {"auto", "direct", "krylov"}
        How each policy is evaluated.
    return_history : bool
        Keep the values of every evaluated policy in ``result.history``.
    callback : callable, optional
        Called as ``callback(k, residual)`` after the k-th improvement step, with the Bellman
        optimality residual of the policy just evaluated (progress reports).

    Returns
    -------
    SolverResult
        ``V`` the values of the final policy, ``residuals[k]`` the Bellman optimality residual
        of the k-th policy's values, ``extra["krylov_iterations"]`` and ``extra["changes"]``
        (states that changed action per step).
    """
    t0 = time.perf_counter()
    cfg = PolicyIterationConfig(epsilon=epsilon, max_iter=int(max_iter), evaluation=evaluation)
    gamma = mdp.gamma
    S = mdp.n_states
    thr = vi_threshold(cfg.epsilon, gamma)
    if gamma < 1.0:
        lin_tol = thr / 4.0 if math.isfinite(thr) else 1e-10  # gamma = 0: any accuracy will do
    else:
        lin_tol = min(1e-10, cfg.epsilon / 4.0)
    arr = kernels.effective_arrays(mdp)

    if policy0 is None:
        policy = proper_start_policy(mdp) if gamma >= 1.0 else greedy(mdp.r_sa)
    else:
        policy = np.asarray(policy0)
        if policy.shape != (S,) or not np.issubdtype(policy.dtype, np.integer):
            raise PolicyError(f"policy iteration needs a deterministic start policy of {S} actions, got shape {policy.shape}")
        policy_arrays(mdp, policy)  # validates range
        policy = policy.astype(np.int64)

    V = np.zeros(S)
    residuals: list[float] = []
    changes: list[int] = []
    history: list[np.ndarray] | None = [] if return_history else None
    krylov_iters = 0
    converged, reason = False, ""
    # Inexact evaluation: while the policy still changes, each solve only needs to be accurate
    # relative to how far the last values were from optimal (Bellman residual `prev_res`);
    # once the policy is stable it is solved to the certificate's accuracy.
    # (max over actions column by column: NumPy's max along a short last axis is 3x slower)
    prev_res = float(np.max(np.abs(functools.reduce(np.maximum, mdp.r_sa.T)))) if S else 0.0
    final_tol = lin_tol
    tight = False
    r0 = None
    Q, Q_of = None, None
    evaluated = policy
    # Buffers reused by every step (a fresh 1M-state step faulted in ~300 MB): the Krylov buffers,
    # the policy's rows, Q, and two sets of the new policy and its r0 (one is read while the
    # other is written).
    work = None if cfg.evaluation == "direct" else krylov.GmresWork(S)  # (untouched pages cost nothing)
    outs = [(np.empty(S, dtype=np.int64), np.empty(S)) for _ in range(2)]
    Q_buf = np.empty(S * mdp.n_actions)
    pol, pol_of = None, None
    k = 0
    while True:
        k += 1
        tol_k = final_tol if (tight or cfg.evaluation == "direct") else max(final_tol, INEXACT_FACTOR * prev_res)
        if tol_k <= TIGHTEN_WITHIN * final_tol:  # nearly there: a few more products may save a whole step
            tol_k = final_tol
        if pol_of is not policy:
            pol, pol_of = kernels.deterministic_policy_arrays(arr, policy, out=pol, out_policy=pol_of, padded=True), policy
        try:
            V, info = solve_policy_system(mdp, pol, method=cfg.evaluation, tol=tol_k, V0=V, r0=r0, work=work)
        except ImproperPolicyError as exc:
            if k == 1:
                raise ImproperPolicyError(f"the start policy cannot be evaluated: {exc}") from None
            reason = f"policy {k} cannot be evaluated: {exc}"
            k -= 1
            break
        except ConvergenceError as exc:
            reason = f"evaluation of policy {k} failed: {exc}"
            k -= 1
            break
        krylov_iters += info["krylov_iterations"]
        evaluated = policy  # V is this policy's value
        if history is not None:
            history.append(V.copy())
        scale = max(1.0, kernels.norms(V)[1] if S else 1.0)  # (||V||_inf in one threaded pass, no temporary)
        atol = min(thr / 4.0, 1e-9 * scale) if gamma < 1.0 else 1e-12 * scale
        if not tight:
            atol = max(atol, min(tol_k, prev_res))  # changes smaller than the solve's error are noise
        # Improvement as one compiled pass (same rule as improve_policy): new policy, how many
        # states changed, the Bellman optimality residual of V, and V's residual for the new system.
        # Q is written only by a pass that can be the last (its solve reached the certificate's
        # accuracy): writing it costs a third of the pass, and the rare miss one Q pass at the end.
        pi_buf, r0_buf = outs[1] if outs[0][0] is policy else outs[0]  # never the policy being improved
        maybe_last = min(tol_k, info["residual"]) <= final_tol
        new_policy, n_changed, res, r0, Q = kernels.improve(arr, V, gamma, policy, atol,
                                                            out=(pi_buf, r0_buf, Q_buf if maybe_last else None))
        Q_of = V if Q is not None else None
        residuals.append(res)
        if callback is not None:
            callback(k, res)
        changes.append(n_changed)
        prev_res = res
        if n_changed == 0:
            # A solve asked for a loose tolerance may have reached the tight one: then both of the
            # certificate's residuals (the solve's, checked; V's optimality residual, just computed)
            # are already where a tight solve would have to bring them.
            certified = gamma < 1.0 and res <= thr and info["residual"] <= final_tol
            if tol_k > final_tol and not certified:  # stable on an inexact solve: solve exactly and look again
                tight = True
                continue
            if certified or gamma >= 1.0:
                converged = True
                reason = f"policy stable after {k} evaluations; ||T V - V|| = {res:.3g}" + (
                    f" < {thr:.3g}" if gamma < 1.0 else "")
                break
            if final_tol > thr * 1e-4:  # stable but not yet certified: solve more accurately
                final_tol /= 10.0
                tight = True
                continue
            reason = f"policy stable but ||T V - V|| = {res:.3g} stays above {thr:.3g}"
            break
        if k >= cfg.max_iter:
            reason = f"budget max_iter={cfg.max_iter} spent; {n_changed} states still change action"
            break
        policy = new_policy
        tight = False

    if Q is None or Q_of is not V:  # Q of the returned V (the last pass computed it, unless a solve failed)
        Q = kernels.q_values(arr, V, gamma)
        certificate = optimality_residual(Q, V)
    else:  # that pass's ||T V - V||_inf: the same maximum over the same Q of this V, in float64
        certificate = residuals[-1]
    V, Q = utility_view(mdp, V, Q)
    return solver_result(
        V, Q, evaluated, k, residuals, converged, reason, t0, history=history, algo="policy iteration",
        gamma=gamma, epsilon=cfg.epsilon, threshold=thr, residual=certificate,
        error_bound=value_error_bound(certificate, gamma),
        extra={"evaluation": cfg.evaluation, "krylov_iterations": krylov_iters, "changes": changes},
    )
