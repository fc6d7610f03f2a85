"""Policy evaluation: iterative (synchronous or in-place) and exact (a sparse linear solve).

Iterative evaluation repeats the expectation backup
``v_{k+1}(s) = sum_a pi(a|s) sum_s' p(s'|s,a) [r + gamma v_k(s')]`` until
``||v_{k+1} - v_k||_inf < theta`` (Sutton & Barto, section 4.1). The synchronous version keeps
two arrays, so ``v_k`` are the lecture's tables; the in-place version (Gauss-Seidel) updates
states in index order and reads the values already updated in the same sweep.

Exact evaluation solves ``(I - gamma P_pi) v = r_pi``: a sparse LU factorization for small
models, a Krylov solver for large ones (deflated Richardson, GMRES where it contracts slowly;
warm-started, residual-checked).

Under ``gamma = 1`` a policy can be *improper*: from some states it never reaches a terminal
state. Its values are finite only when it collects no reward where it loops forever; then
they are 0 there. Otherwise :class:`~bellmanrl.errors.ImproperPolicyError` is raised before
any iteration starts, naming a state, instead of looping or returning garbage; or, with
``evaluate_exact(..., improper="nan")`` (tracking a learner's greedy policy), NaN at the states
whose value diverges. :func:`policy_value` is the one number a comparison or a tuner needs:
the exact expected return from the start, with the episode's time limit where the
infinite-horizon value diverges.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from bellmanrl.errors import ConfigError, ConvergenceError, ImproperPolicyError
from bellmanrl.mdp.model import TabularMDP, policy_matrix
from bellmanrl.mdp.policy import greedy
from bellmanrl.planning import kernels, krylov
from bellmanrl.planning.result import SolverResult, solver_result, utility_view, value_error_bound

#: Models with at most this many states are evaluated exactly by sparse LU, larger ones by the Krylov solve.
DIRECT_MAX_STATES = 2000
#: Default sweep budget of iterative evaluation.
DEFAULT_MAX_SWEEPS = 100_000
EVALUATION_METHODS = ("synchronous", "in-place")


# ---------------------------------------------------------------------- the policy's chain
def policy_arrays(mdp: TabularMDP, policy: np.ndarray) -> kernels.CSRArrays:
    """``P_pi`` and ``r_pi`` of a policy (``(S,)`` actions or ``(S, A)`` matrix) as kernel arrays."""
    pi = np.asarray(policy)
    if pi.ndim == 1:
        policy_matrix(pi, mdp.n_states, mdp.n_actions)  # validates length and range
        return kernels.deterministic_policy_arrays(kernels.effective_arrays(mdp), pi.astype(np.int64))
    P_pi, r_pi = mdp.policy_model(pi)  # validates the matrix
    return kernels.policy_arrays_from_csr(P_pi, r_pi)


def _csr(pol: kernels.CSRArrays) -> sp.csr_matrix:
    return sp.csr_matrix((pol.data, pol.indices, pol.indptr), shape=(pol.n_states, pol.n_states))


def never_terminating(pol: kernels.CSRArrays, tol: float = 1e-12) -> np.ndarray:
    """States from which the policy's chain can never reach a terminal state.

    ``P_pi`` has terminal rows and columns removed, so a state "leaks" to termination when its
    row sums to less than one. A state can terminate iff some leaking state is reachable from
    it; the others form closed classes that loop forever.
    """
    S = pol.n_states
    row_sum = np.bincount(np.repeat(np.arange(S), np.diff(pol.indptr)), weights=pol.data, minlength=S)
    return ~can_reach(pol, row_sum < 1.0 - tol)


def can_reach(pol: kernels.CSRArrays, targets: np.ndarray) -> np.ndarray:
    """States from which the policy's chain reaches some state of the mask ``targets`` (with
    positive probability, in zero or more steps): reverse reachability from a virtual sink
    that every target points to."""
    return _reached(_csr(pol).T, targets)


def reachable_from(pol: kernels.CSRArrays, sources: np.ndarray) -> np.ndarray:
    """States the policy's chain can visit (with positive probability, in zero or more steps)
    when it starts in some state of the mask ``sources``."""
    return _reached(_csr(pol), sources)


def _reached(G: sp.spmatrix, sources: np.ndarray) -> np.ndarray:
    """Mask of the nodes of the directed graph ``G`` (edge ``i -> j`` where ``G[i, j] != 0``)
    reachable from the mask ``sources``: breadth-first search from a virtual node joined to them."""
    G = sp.csr_matrix(G)
    S = G.shape[0]
    idx = np.flatnonzero(sources)
    if not idx.size:
        return np.zeros(S, dtype=bool)
    edges = sp.csr_matrix((np.ones(G.nnz), G.indices, G.indptr), shape=(S, S))
    source_row = sp.csr_matrix((np.ones(idx.size), (np.zeros(idx.size, dtype=np.int64), idx)), shape=(1, S))
    A = sp.vstack([sp.hstack([edges, sp.csr_matrix((S, 1))]), sp.hstack([source_row, sp.csr_matrix((1, 1))])]).tocsr()
    order = csgraph.breadth_first_order(A, S, directed=True, return_predecessors=False)
    reached = np.zeros(S + 1, dtype=bool)
    reached[order] = True
    return reached[:S]


IMPROPER_MODES = ("raise", "nan")


def check_proper(mdp: TabularMDP, pol: kernels.CSRArrays, gamma: float, improper: str = "raise") -> np.ndarray:
    """Under ``gamma = 1``, raise :class:`ImproperPolicyError` when values would diverge.

    Returns the mask of never-terminating states (all False for ``gamma < 1``, where every
    policy has finite values). Those states must collect no expected reward: their value is
    then 0. ``improper="nan"`` returns the mask instead of raising (see :func:`evaluate_exact`).
    """
    S = pol.n_states
    if gamma < 1.0:
        return np.zeros(S, dtype=bool)
    loop = never_terminating(pol)
    bad = loop & (np.abs(pol.reward) > 0.0)
    if bad.any() and improper == "raise":
        s = int(np.flatnonzero(bad)[0])
        raise ImproperPolicyError(
            f"under gamma = 1 the policy never reaches a terminal state from state {s} "
            f"({mdp.state_labels[s]}) and collects reward {pol.reward[s]:g} per visit there, so its value "
            f"diverges ({int(loop.sum())} state(s) never terminate); use gamma < 1 or a policy that terminates"
        )
    return loop


# ---------------------------------------------------------------------- iterative evaluation
def evaluate_policy(
    mdp: TabularMDP,
    policy: np.ndarray,
    theta: float = 1e-8,
    method: str = "synchronous",
    max_iter: int | None = None,
    return_history: bool = False,
    V0: np.ndarray | None = None,
    callback: Callable[[int, float], None] | None = None,
) -> SolverResult:
    """Iterative policy evaluation, stopping when ``||v_{k+1} - v_k||_inf < theta``.

    Parameters
    ----------
    mdp : TabularMDP
        The model (its ``gamma`` is used; see :meth:`TabularMDP.with_gamma`).
    policy : array_like
        ``(S,)`` actions or ``(S, A)`` action probabilities.
    theta : float
        Stopping threshold on the largest change of a value in one sweep.
    method : {"synchronous", "in-place"}
        Two arrays (the lecture's ``v_k`` tables) or Gauss-Seidel in state-index order.
    max_iter : int, optional
        Sweep budget (default 100,000); reaching it gives ``converged=False``.
    return_history : bool
        Keep ``v_0, v_1, ..., v_k`` in ``result.history``.
    V0 : array_like, optional
        Start values (default zeros; terminal states are always 0).
    callback : callable, optional
        Called as ``callback(iteration, residual)`` after each sweep (progress reports).

    Returns
    -------
    SolverResult
        ``V`` is ``v_k`` at the stop, ``residuals[k-1] = ||v_k - v_{k-1}||_inf``; ``residual``
        is ``||T_pi V - V||_inf`` of the returned V and ``error_bound`` the implied bound
        ``residual / (1 - gamma)`` on ``||V - v_pi||_inf``.

    Raises
    ------
    ImproperPolicyError
        Under gamma = 1 when the policy loops forever somewhere with non-zero reward.
    ConfigError
        For a bad ``theta``, ``method`` or ``max_iter``.
    """
    t0 = time.perf_counter()
    if method not in EVALUATION_METHODS:
        raise ConfigError(f"evaluation method must be one of {', '.join(EVALUATION_METHODS)}; got {method!r}")
    theta = _positive(theta, "theta")
    max_iter = DEFAULT_MAX_SWEEPS if max_iter is None else int(max_iter)
    if max_iter < 1:
        raise ConfigError(f"max_iter must be at least 1, got {max_iter}")
    gamma = mdp.gamma
    pol = policy_arrays(mdp, policy)
    loop = check_proper(mdp, pol, gamma)

    V = start_values(mdp, V0)
    V[loop] = 0.0  # zero-reward loops that never terminate are worth 0 (gamma = 1)
    history = [V.copy()] if return_history else None
    residuals: list[float] = []
    buf = np.empty_like(V)
    converged = False
    for _ in range(max_iter):
        if method == "synchronous":
            delta = kernels.expectation_sweep(pol, V, gamma, buf)
            V, buf = buf, V
        else:
            delta = kernels.gauss_seidel_expectation(pol, V, gamma)
        residuals.append(delta)
        if callback is not None:
            callback(len(residuals), delta)
        if history is not None:
            history.append(mdp.values_with_terminals(V))  # a copy; terminals at their utilities if any
        if delta < theta:
            converged = True
            break
    k = len(residuals)
    if converged:
        reason = f"largest change {residuals[-1]:.3g} < theta {theta:g} after {k} sweeps"
    else:
        reason = f"sweep budget max_iter={max_iter} spent; last change {residuals[-1]:.3g} >= theta {theta:g}"
    certificate = kernels.expectation_sweep(pol, V, gamma, buf)
    Q = kernels.q_values(kernels.effective_arrays(mdp), V, gamma)
    pi = np.asarray(policy)
    greedy_pi = pi.astype(np.int64) if pi.ndim == 1 else greedy(Q)
    V, Q = utility_view(mdp, V, Q)
    return solver_result(
        V, Q, greedy_pi, k, residuals, converged, reason, t0, history=history,
        algo=f"policy evaluation ({method})", gamma=gamma, epsilon=theta, threshold=theta,
        residual=certificate, error_bound=value_error_bound(certificate, gamma),
        evaluated_policy=policy_matrix(pi, mdp.n_states, mdp.n_actions),
    )


# ---------------------------------------------------------------------- exact evaluation
def evaluate_exact(
    mdp: TabularMDP,
    policy: np.ndarray,
    method: str = "auto",
    tol: float = 1e-10,
    V0: np.ndarray | None = None,
    improper: str = "raise",
) -> np.ndarray:
    """``v_pi`` from the linear system ``(I - gamma P_pi) v = r_pi``.

    Parameters
    ----------
    mdp : TabularMDP
    policy : array_like
        ``(S,)`` actions or ``(S, A)`` action probabilities.
    method : {"auto", "direct", "krylov"}
        Sparse LU (SuperLU) or the Krylov solve (deflated Richardson, GMRES where it contracts
        slowly); ``"auto"`` takes LU up to ``DIRECT_MAX_STATES`` states.
    tol : float
        Largest accepted ``||r_pi + gamma P_pi v - v||_inf`` for the Krylov solve (also checked
        after LU).
    V0 : array_like, optional
        Warm start for the Krylov solve.
    improper : {"raise", "nan"}
        Under gamma = 1, what a policy that loops forever with non-zero reward gives: an
        :class:`ImproperPolicyError` (default), or a value per state for tracking a learner's
        greedy policy: NaN at each never-terminating state from which a rewarding loop state is
        reachable, 0 at the other never-terminating states, and at states that can terminate
        the solution of the system with every never-terminating state counted as 0.

    Raises
    ------
    ImproperPolicyError
        Under gamma = 1 when the policy loops forever with non-zero reward (the system is
        singular or its solution meaningless), unless ``improper="nan"``.
    ConvergenceError
        When the Krylov solver cannot reach ``tol``.
    """
    if improper not in IMPROPER_MODES:
        raise ConfigError(f"improper must be one of {', '.join(IMPROPER_MODES)}; got {improper!r}")
    pol = policy_arrays(mdp, policy)
    V, _ = solve_policy_system(mdp, pol, method=method, tol=tol, V0=V0, improper=improper)
    return V


def policy_value(mdp: TabularMDP, policy: np.ndarray, horizon: int | None = None, start: int | None = None) -> float:
    """The exact expected return of ``policy`` from the start: ``sum_s initial(s) v_pi(s)``.

    Only the states the policy can reach from the start enter the linear system
    ``(I - gamma P_pi) v = r_pi``, so the value of a policy that visits a few hundred of a
    model's states costs a few hundred states (threshold searches rely on this), and the
    value of a state the start never reaches cannot make the start's value undefined.

    Under ``gamma = 1`` a reachable state from which the episode never ends (under ``pi`` it
    cannot reach a terminal state) is worth 0 when no reward is collected there, and the rest
    is solved exactly. When reward *is* collected forever the infinite-horizon value diverges,
    and the ``horizon``-step value (the time limit, as the episode is really played) is
    returned instead.

    Parameters
    ----------
    mdp : TabularMDP
    policy : array_like
        ``(S,)`` actions or ``(S, A)`` action probabilities.
    horizon : int, optional
        The episode's time limit, used only where the infinite-horizon value diverges.
    start : int, optional
        Start from this state instead of the model's ``initial`` distribution.

    Raises
    ------
    ImproperPolicyError
        Under ``gamma = 1`` when the policy collects reward forever from a reachable state and
        no ``horizon`` is given.
    """
    pol = policy_arrays(mdp, policy)
    S = pol.n_states
    if start is None:
        init = np.asarray(mdp.initial, dtype=np.float64)
    else:
        s0 = int(start)
        if not 0 <= s0 < S:
            raise ConfigError(f"start state {start!r} is not in 0..{S - 1}")
        init = np.zeros(S)
        init[s0] = 1.0
    idx = np.flatnonzero(reachable_from(pol, init > 0.0))
    P = _csr(pol)[idx][:, idx]
    r, w = pol.reward[idx], init[idx]
    gamma = float(mdp.gamma)
    if gamma < 1.0:
        v = spla.spsolve((sp.identity(idx.size, format="csc") - gamma * P).tocsc(), r)
        return float(np.dot(w, np.atleast_1d(v)))
    leak = np.asarray(P.sum(axis=1)).ravel() < 1.0 - 1e-12  # mass leaving to a terminal state
    ends = _reached(P.T, leak)
    if np.any(np.abs(r[~ends]) > 0.0):
        if horizon is None:
            s = int(idx[np.flatnonzero(~ends & (np.abs(r) > 0.0))[0]])
            raise ImproperPolicyError(
                f"under gamma = 1 the policy collects reward forever from state {s} ({mdp.state_labels[s]}), "
                f"which the start reaches, and there is no time limit (horizon) to stop the episode"
            )
        v = np.zeros(idx.size)
        for _ in range(int(horizon)):
            v = r + P @ v
        return float(np.dot(w, v))
    v = np.zeros(idx.size)
    keep = np.flatnonzero(ends)
    if keep.size:
        M = (sp.identity(keep.size, format="csc") - P[keep][:, keep]).tocsc()
        v[keep] = np.atleast_1d(spla.spsolve(M, r[keep]))
    return float(np.dot(w, v))


def solve_policy_system(
    mdp: TabularMDP,
    pol: kernels.CSRArrays,
    method: str = "auto",
    tol: float = 1e-10,
    V0: np.ndarray | None = None,
    gamma: float | None = None,
    r0: np.ndarray | None = None,
    improper: str = "raise",
    work: krylov.GmresWork | None = None,
) -> tuple[np.ndarray, dict]:
    """Solve ``(I - gamma P_pi) v = r_pi`` for prepared policy arrays; return ``(v, info)``.

    ``info`` holds ``method``, ``krylov_iterations`` and the checked sup-norm ``residual``
    ``||r_pi + gamma P_pi v - v||_inf`` (of the solution before any NaN is set). ``r0``, the
    residual of ``V0`` if known, saves the Krylov solve a product. ``improper`` as in
    :func:`evaluate_exact`. ``work``: the Krylov buffers, for a caller that solves many systems
    of this size (they also remember that Richardson was too slow on the last of them).
    """
    gamma = mdp.gamma if gamma is None else float(gamma)
    if method not in ("auto", "direct", "krylov"):
        raise ConfigError(f"exact evaluation method must be auto, direct or krylov; got {method!r}")
    tol = _positive(tol, "tol")
    S = pol.n_states
    loop = check_proper(mdp, pol, gamma, improper)
    if method == "auto":
        method = "direct" if S <= DIRECT_MAX_STATES else "krylov"
    keep = np.flatnonzero(~loop)  # never-terminating states have value 0 (checked above) or NaN (set below)
    V = np.zeros(S)
    info = {"method": method, "krylov_iterations": 0}
    if keep.size:
        if method == "direct":
            P = _csr(pol)
            if loop.any():
                P = P[keep][:, keep]
            M = (sp.identity(keep.size, format="csc") - gamma * P).tocsc()
            try:
                V[keep] = spla.spsolve(M, pol.reward[keep])
            except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
                raise ImproperPolicyError(f"the policy's linear system is singular ({exc})") from None
            if not np.all(np.isfinite(V)):
                raise ImproperPolicyError("the policy's linear system is singular: its solution is not finite")
        else:
            x0 = start_values(mdp, V0)
            x0[loop] = 0.0
            if r0 is not None and loop.any():
                r0 = None
            V, residual, iters = _krylov(pol, gamma, tol, x0, loop, r0, work)
            info["krylov_iterations"] = iters
    if method == "direct" or not keep.size or loop.any():  # (pinning loop states changes residuals)
        residual = kernels.expectation_sweep(pol, V, gamma, np.empty(S))
    info["residual"] = residual
    if method == "krylov" and residual > tol:
        raise ConvergenceError(f"the Krylov solve reached residual {residual:.3g}, above the asked {tol:.3g}")
    if loop.any():
        rewarding = loop & (np.abs(pol.reward) > 0.0)  # empty unless improper="nan"
        if rewarding.any():
            V[loop & can_reach(pol, rewarding)] = np.nan
    return V, info


def _krylov(pol: kernels.CSRArrays, gamma: float, tol: float, x0: np.ndarray, loop: np.ndarray,
            r0: np.ndarray | None = None, work: krylov.GmresWork | None = None) -> tuple[np.ndarray, float, int]:
    """Deflated Richardson, then GMRES where it contracts too slowly (:mod:`bellmanrl.planning.krylov`),
    on ``(I - gamma P_pi) v = r_pi``, sup-norm checked."""
    if loop.any():
        b = pol.reward.copy()
        b[loop] = 0.0
    else:
        b = pol.reward
    deflation = krylov.constant_deflation_coefficient(gamma) if not loop.any() else 0.0
    used, budget, slow = 0, 3000, True
    if work is None or not work.richardson_slow:  # (a slow phase on these buffers: the last policy's chain mixed slowly)
        x0, r0, res, used, slow = krylov.richardson(lambda x, out: kernels.policy_residual(pol, x, gamma, b, out),
                                                    x0, tol, max_matvecs=budget, r0=r0, deflation=deflation, work=work)
    if slow:
        x0, res, more = krylov.gmres(lambda v, shift, out: kernels.apply_I_minus_gamma_P(pol, v, gamma, shift, out),
                                     b, x0, tol, r0=r0, deflation=deflation, work=work,
                                     max_matvecs=budget - used)
        used += more
    if loop.any():  # states of zero-reward loops are pinned at 0 (their rows are r = 0, v = P v)
        x0[loop] = 0.0
    return x0, res, used


def start_values(mdp: TabularMDP, V0: np.ndarray | None) -> np.ndarray:
    """A solver's start values: a copy of ``V0`` (zeros if None) with terminal states set to 0."""
    if V0 is None:
        return np.zeros(mdp.n_states)
    V = np.array(V0, dtype=np.float64).ravel()
    if V.shape != (mdp.n_states,):
        raise ConfigError(f"start values have {V.size} entries, expected {mdp.n_states}")
    V[mdp.terminal] = 0.0
    return V


def _positive(x: float, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a positive number, got {x!r}") from None
    if not (v > 0.0 and np.isfinite(v)):
        raise ConfigError(f"{name} must be a positive number, got {x!r}")
    return v
