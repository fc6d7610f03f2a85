"""The average-reward criterion: relative value iteration and average-reward policy iteration.

Undiscounted, over an infinite horizon, a policy earns ``g = lim (1/N) E[sum_t r_t]`` per
step. For a *unichain* model (every stationary policy's chain has one recurrent class, plus
transient states) the gain ``g*`` is the same from every state and solves, with the relative
values ``h`` (defined up to a constant),

    g + h(s) = max_a [ r(s, a) + sum_s' P(s'|s,a) h(s') ]        (Puterman 1994, eq. 8.4.1).

Relative value iteration (Puterman Sec. 8.5.5) repeats ``w = T h`` and ``h = w - w(ref)``;
for every ``h``, ``min_s (T h - h)(s) <= g* <= max_s (T h - h)(s)`` (Puterman Thm. 8.5.5), so
the span of ``T h - h`` is a certified bracket on the gain and the stopping rule is
``span < epsilon`` (pymdptoolbox's rule too; its default epsilon is 0.01, ours 1e-8). A
periodic optimal chain can make the span oscillate: ``tau < 1`` runs the aperiodicity
transform ``P' = tau P + (1 - tau) I``, which keeps the gain and the optimal policies
(Puterman Sec. 8.5.4; relative values scale by ``1/tau``, undone on return).

Average-reward policy iteration (Puterman Sec. 8.6.1) evaluates a policy exactly,
``g 1 + (I - P_pi) h = r_pi`` with ``h(ref) = 0``, improves greedily (keeping the current
action on ties) and stops when the policy is stable; the same span certifies the result.

Multichain models are refused with :class:`~bellmanrl.errors.MultichainError`. Whether every
policy is unichain cannot be checked in reasonable time (Tsitsiklis 2007: NP-hard), so we
check what can be: the graph of all actions together must have one closed class (otherwise
no policy is unichain), and every policy the solvers evaluate or return must have one
recurrent class. Terminal states count as absorbing states with reward 0.

Both return a :class:`SolverResult` with ``gain``, ``bias`` (the relative values shifted so
that the returned policy's stationary distribution weights them to 0, i.e. the policy's bias),
``V = bias``, ``Q(s, a) = r(s, a) + sum_s' P(s'|s,a) bias(s') - g`` and the greedy ``policy``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from bellmanrl.errors import ConfigError, MultichainError
from bellmanrl.mdp.chain import GTH_MAX_STATES, closed_classes, gth_stationary, iterative_stationary
from bellmanrl.mdp.model import CSRArrays, TabularMDP, policy_matrix
from bellmanrl.mdp.policy import greedy
from bellmanrl.planning import kernels
from bellmanrl.planning.result import SolverResult
from bellmanrl.validation import Validated, positive_number

@dataclass(frozen=True)
class AverageRewardConfig(Validated):
    """Settings of :func:`relative_value_iteration` and :func:`average_policy_iteration`."""

    epsilon: float = 1e-8
    """Stop when the gain bracket ``span(T h - h)`` is below this."""
    max_iter: int = 100_000
    """Iteration budget (sweeps for RVI, policy changes for policy iteration)."""
    tau: float = 1.0
    """Aperiodicity transform weight in (0, 1]: ``P' = tau P + (1 - tau) I`` (RVI only)."""
    ref: int = 0
    """Reference state whose relative value is pinned to 0 during the iterations."""

    def __post_init__(self) -> None:
        need = self.need
        need(positive_number(self.epsilon), f"epsilon must be a positive number, got {self.epsilon!r}")
        need(int(self.max_iter) >= 1, f"max_iter must be at least 1, got {self.max_iter}")
        need(0.0 < float(self.tau) <= 1.0, f"tau must lie in (0, 1], got {self.tau}")
        need(int(self.ref) >= 0, f"ref must be a state index, got {self.ref}")


# ---------------------------------------------------------------------- the undiscounted model
def average_arrays(mdp: TabularMDP) -> CSRArrays:
    """Kernel arrays of the full stochastic model: every transition, and a self-loop at every terminal row.

    The discounted solvers drop the terminal columns (value 0 as a successor); here a terminal
    state is what it is in the long run, an absorbing state with reward 0, reached as before.
    """
    S, A = mdp.n_states, mdp.n_actions
    keep = sp.diags(np.repeat(~mdp.terminal, A).astype(np.float64), format="csr")
    term_rows = np.flatnonzero(np.repeat(mdp.terminal, A))
    loops = sp.csr_matrix((np.ones(term_rows.size), (term_rows, term_rows // A)), shape=mdp.P_csr.shape)
    full = (keep @ mdp.P_csr + loops).tocsr()
    full.eliminate_zeros()
    full.sort_indices()
    return CSRArrays(
        np.ascontiguousarray(full.indptr, dtype=np.int64),
        np.ascontiguousarray(full.indices, dtype=np.int32),
        np.ascontiguousarray(full.data, dtype=np.float64),
        np.ascontiguousarray(mdp.r_sa.ravel(), dtype=np.float64),
        S,
        A,
    )


def _csr(arr: CSRArrays) -> sp.csr_matrix:
    return sp.csr_matrix((arr.data, arr.indices, arr.indptr), shape=(arr.n_states * arr.n_actions, arr.n_states))


def _names(mdp: TabularMDP, classes: list[np.ndarray]) -> str:
    def one(c: np.ndarray) -> str:
        labels = [mdp.state_labels[i] for i in c[:5]]
        return "{" + ", ".join(labels) + (", ..." if c.size > 5 else "") + "}"

    return " ".join(one(c) for c in classes[:4]) + (" ..." if len(classes) > 4 else "")


def check_union_graph(mdp: TabularMDP, arr: CSRArrays) -> None:
    """Refuse a model in which no policy can be unichain: two closed classes under all actions together."""
    S, A = mdp.n_states, mdp.n_actions
    union = sp.csr_matrix((np.ones(S * A), (np.repeat(np.arange(S), A), np.arange(S * A))), shape=(S, S * A)) @ _csr(arr)
    classes = closed_classes(union.tocsr())
    if len(classes) > 1:
        raise MultichainError(
            f"{mdp.name or 'the model'} is multichain: {len(classes)} closed classes {_names(mdp, classes)} that no "
            "action leaves, so every policy has several recurrent classes and the gain depends on the start; "
            "the average-reward solvers need a unichain model (use a discount, or solve each class on its own)"
        )


def policy_chain(arr: CSRArrays, policy: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """``P_pi`` (``S x S`` CSR) and ``r_pi`` of a deterministic policy on the undiscounted arrays."""
    pol = kernels.deterministic_policy_arrays(arr, policy)
    return sp.csr_matrix((pol.data, pol.indices, pol.indptr), shape=(arr.n_states, arr.n_states)), pol.reward


def recurrent_class(mdp: TabularMDP, P_pi: sp.csr_matrix, what: str) -> np.ndarray:
    """The one recurrent class of a policy's chain; :class:`MultichainError` when there are several."""
    classes = closed_classes(P_pi)
    if len(classes) > 1:
        raise MultichainError(
            f"{what} has {len(classes)} recurrent classes {_names(mdp, classes)}: the model is multichain and "
            "the average-reward solvers need every policy to be unichain"
        )
    return classes[0]


def stationary_of(P_pi: sp.csr_matrix, recurrent: np.ndarray) -> np.ndarray:
    """The stationary distribution of a unichain ``P_pi`` (zero on transient states)."""
    block = P_pi[recurrent][:, recurrent]
    if recurrent.size <= GTH_MAX_STATES:
        pc = gth_stationary(block.toarray())
    else:
        pc, _, _, _ = iterative_stationary(block, tol=1e-13)
    pi = np.zeros(P_pi.shape[0])
    pi[recurrent] = pc
    return pi


def _finish(mdp: TabularMDP, arr: CSRArrays, h: np.ndarray, *, t0: float, algo: str, cfg: AverageRewardConfig,
            iterations: int, residuals: list[float], converged: bool, reason: str, extra: dict) -> SolverResult:
    """Gain, bias, greedy policy and the span certificate of the relative values ``h``."""
    Q = kernels.q_values(arr, h, 1.0)
    diff = Q.max(axis=1) - h
    lo, hi = float(diff.min()), float(diff.max())
    policy = greedy(Q, tol=1e-12 * max(1.0, float(np.max(np.abs(Q)))))
    P_pi, r_pi = policy_chain(arr, policy)
    pi = stationary_of(P_pi, recurrent_class(mdp, P_pi, "the greedy policy"))
    gain_pi = float(pi @ r_pi)  # the exact gain of the returned policy
    bias = h - float(pi @ h)
    extra.update(gain_lower=lo, gain_upper=hi, gain_of_policy=gain_pi)
    return SolverResult(
        V=bias,
        Q=Q - float(pi @ h) - 0.5 * (lo + hi),
        policy=policy,
        iterations=iterations,
        residuals=np.asarray(residuals),
        converged=converged,
        stop_reason=reason,
        wall_time=time.perf_counter() - t0,
        algo=algo,
        gamma=1.0,
        epsilon=cfg.epsilon,
        threshold=cfg.epsilon,
        residual=hi - lo,
        error_bound=hi - lo,
        extra=extra,
        gain=0.5 * (lo + hi),
        bias=bias,
    )


# ---------------------------------------------------------------------- relative value iteration
def relative_value_iteration(mdp: TabularMDP, epsilon: float = 1e-8, max_iter: int = 100_000, tau: float = 1.0,
                             ref: int = 0) -> SolverResult:
    """Solve a unichain model for the average reward by relative value iteration.

    Parameters
    ----------
    mdp : TabularMDP
        Its discount is ignored (the criterion is undiscounted).
    epsilon : float
        Stop when ``span(T h - h) < epsilon``: the gain is then known within ``epsilon``.
    max_iter : int
        Sweep budget; spending it gives ``converged=False``.
    tau : float
        Aperiodicity transform (1 = none); use 0.5 if the span oscillates.
    ref : int
        State pinned to relative value 0.

    Returns
    -------
    SolverResult
        ``gain`` (midpoint of the certified bracket, ``extra["gain_lower"]``/``["gain_upper"]``),
        ``bias``, ``policy``; ``iterations`` counts Bellman backups (pymdptoolbox's ``iter``).
    """
    t0 = time.perf_counter()
    cfg = AverageRewardConfig(epsilon=epsilon, max_iter=max_iter, tau=tau, ref=ref)
    if cfg.ref >= mdp.n_states:
        raise ConfigError(f"ref state {cfg.ref} is out of range 0..{mdp.n_states - 1}")
    arr = average_arrays(mdp)
    check_union_graph(mdp, arr)
    if cfg.tau < 1.0:
        P = _csr(arr) * cfg.tau
        rows = np.arange(mdp.n_states * mdp.n_actions)
        P = (P + sp.csr_matrix((np.full(rows.size, 1.0 - cfg.tau), (rows, rows // mdp.n_actions)), shape=P.shape)).tocsr()
        P.sort_indices()
        work = CSRArrays(P.indptr.astype(np.int64), P.indices.astype(np.int32), P.data, arr.reward, arr.n_states,
                         arr.n_actions)
    else:
        work = arr
    h = np.zeros(mdp.n_states)
    w = np.empty_like(h)
    residuals: list[float] = []
    converged, reason, k = False, "", 0
    for k in range(1, int(cfg.max_iter) + 1):
        Q = kernels.q_values(work, h, 1.0)
        np.max(Q, axis=1, out=w)
        diff = w - h
        span = float(diff.max() - diff.min())
        residuals.append(span)
        if span < cfg.epsilon:
            converged = True
            reason = f"span(T h - h) = {span:.3g} < {cfg.epsilon:.3g} after {k} sweeps: the gain is bracketed within epsilon"
            break
        if not np.isfinite(span):
            reason = f"relative values became non-finite after {k} sweeps"
            break
        h = w - w[cfg.ref]
    else:
        reason = (f"sweep budget max_iter={cfg.max_iter} spent; span {residuals[-1]:.3g} >= {cfg.epsilon:.3g}"
                  + ("; if the optimal chain is periodic, try tau=0.5" if cfg.tau == 1.0 else ""))
    h = h * cfg.tau  # relative values of the original model (the transform divides them by tau)
    return _finish(mdp, arr, h, t0=t0, algo="relative value iteration", cfg=cfg, iterations=k, residuals=residuals,
                   converged=converged, reason=reason, extra={"tau": cfg.tau, "ref": cfg.ref})


# ---------------------------------------------------------------------- policy iteration
def evaluate_average(mdp: TabularMDP, arr: CSRArrays, policy: np.ndarray, ref: int = 0) -> tuple[float, np.ndarray]:
    """Gain and relative values of a unichain policy: ``g 1 + (I - P_pi) h = r_pi`` with ``h(ref) = 0``.

    The column of ``h(ref)`` is replaced by the column of ``g`` (all ones); the system is
    regular exactly when the policy's chain is unichain, which is checked first.
    """
    P_pi, r_pi = policy_chain(arr, policy)
    recurrent_class(mdp, P_pi, "the evaluated policy")
    S = mdp.n_states
    M = (sp.eye(S, format="csr") - P_pi).tolil()
    M[:, ref] = np.ones((S, 1))
    x = spla.spsolve(M.tocsc(), r_pi)
    g = float(x[ref])
    h = np.array(x, dtype=np.float64)
    h[ref] = 0.0
    return g, h


def average_policy_iteration(mdp: TabularMDP, policy0: np.ndarray | None = None, epsilon: float = 1e-8,
                             max_iter: int = 1000, ref: int = 0) -> SolverResult:
    """Solve a unichain model for the average reward by policy iteration (Puterman Sec. 8.6.1).

    Parameters
    ----------
    mdp : TabularMDP
    policy0 : array_like, optional
        Start policy (default: greedy in the immediate reward).
    epsilon : float
        The returned certificate ``span(T h - h)`` must be below it for ``converged``.
    max_iter : int
        Budget of improvement steps.
    ref : int
        State pinned to relative value 0 in the evaluation.

    Returns
    -------
    SolverResult
        As :func:`relative_value_iteration`; ``residuals`` holds ``span(T h - h)`` of each
        evaluated policy and ``extra["gains"]`` their exact gains (non-decreasing).
    """
    t0 = time.perf_counter()
    cfg = AverageRewardConfig(epsilon=epsilon, max_iter=max_iter, ref=ref)
    if cfg.ref >= mdp.n_states:
        raise ConfigError(f"ref state {cfg.ref} is out of range 0..{mdp.n_states - 1}")
    arr = average_arrays(mdp)
    check_union_graph(mdp, arr)
    S, A = mdp.n_states, mdp.n_actions
    if policy0 is None:
        policy = greedy(mdp.r_sa)
    else:
        policy = policy_matrix(policy0, S, A).argmax(axis=1) if np.ndim(policy0) == 1 else None
        if policy is None:
            raise ConfigError("average-reward policy iteration starts from a deterministic policy (one action per state)")
    gains: list[float] = []
    spans: list[float] = []
    changed, k, h = 0, 0, np.zeros(S)
    for k in range(1, int(cfg.max_iter) + 1):
        g, h = evaluate_average(mdp, arr, policy, cfg.ref)
        gains.append(g)
        Q = kernels.q_values(arr, h, 1.0)
        best = Q.max(axis=1)
        spans.append(float(np.ptp(best - h)))
        tol = 1e-10 * max(1.0, float(np.max(np.abs(Q))))
        keep = Q[np.arange(S), policy] >= best - tol
        new = np.where(keep, policy, greedy(Q, tol=tol))
        changed = int(np.count_nonzero(new != policy))
        if changed == 0:
            break
        policy = new
    stable = changed == 0
    reason = (f"policy stable after {k} evaluations" if stable
              else f"budget max_iter={cfg.max_iter} spent with {changed} state(s) still changing")
    res = _finish(mdp, arr, h, t0=t0, algo="average-reward policy iteration", cfg=cfg, iterations=k,
                  residuals=spans, converged=stable, reason=reason, extra={"ref": cfg.ref, "gains": gains})
    if stable and res.residual >= cfg.epsilon:
        res.converged = False
        res.stop_reason += f"; but span(T h - h) = {res.residual:.3g} >= epsilon {cfg.epsilon:.3g}"
    return res
