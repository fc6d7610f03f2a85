"""Compiled CSR kernels for the Bellman backups of large models.

Every solver of :mod:`bellmanrl.planning` runs its sweeps through these functions, so a
1,000-state grid and a 1,000,000-state random model take the same code path. They work on
the flat arrays of the model's effective transition matrix (CSR, row ``s * A + a``, terminal
rows and columns removed: :meth:`TabularMDP.bellman_arrays`, cached on the model) and never
allocate per state.

Kernels over states are ``numba.njit(parallel=True, cache=True)`` with ``prange`` from
``PARALLEL_MIN_ROWS`` (s, a) rows up, and serial twins below it, where starting threads costs
more than the sweep. Maximum reductions are done per chunk of states (one partial maximum per
chunk, combined in NumPy), which is deterministic whatever the thread count. Gauss-Seidel
sweeps are serial by nature (each state reads the values already updated in this sweep).

Import-time side effect: importing this module sets ``OMP_WAIT_POLICY=PASSIVE`` in the process
environment unless it is already set (a user value wins). Numba's parallel regions run on the
OpenMP threading layer, whose idle threads otherwise spin between kernels and steal the cores
that BLAS and SciPy need in between (GMRES, LU): measured on a loaded two-core machine, policy
iteration on a 300,000-state random model took 12-13 s with ``ACTIVE`` against 2-3 s with ``PASSIVE``.
It must be set before the OpenMP runtime starts, i.e. before the first parallel kernel runs,
hence at import; it also applies to any other OpenMP library the process starts later.
"""

from __future__ import annotations

import contextlib
import os

# Before numba starts its OpenMP threads; why: see the module docstring.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402
import numpy as np
import scipy.sparse as sp

from bellmanrl.mdp.model import CSRArrays, TabularMDP

#: States per chunk of a parallel sweep (one partial maximum per chunk).
CHUNK = 4096


def effective_arrays(mdp: TabularMDP) -> CSRArrays:
    """The arrays of the transitions the Bellman operators use: :meth:`TabularMDP.bellman_arrays`.

    Terminal rows and columns are removed (a terminal state has value 0), as in
    :meth:`TabularMDP.expected_next_value`; ``reward`` is ``r(s, a)`` flattened. Cached on the model.
    """
    return mdp.bellman_arrays()


def _scheduled(per_row: bool):
    """Dynamic scheduling for a parallel call: ``DYNAMIC_CHUNK`` iterations per grab for loops
    over rows, 1 for loops over our own chunks (0 restores Numba's static split)."""
    if DYNAMIC_CHUNK <= 0:
        return contextlib.nullcontext()
    return numba.parallel_chunksize(DYNAMIC_CHUNK if per_row else 1)


def _n_chunks(n: int) -> int:
    return max(1, (n + CHUNK - 1) // CHUNK)


# ---------------------------------------------------------------------- optimality backups
#: Dynamic scheduling of parallel loops (iterations per grab; 0 = Numba's static split). On a
#: shared machine a static split waits for the slowest thread, but measured on a loaded two-core
#: machine dynamic grabs (BELLMANRL_DYNAMIC_CHUNK=4096) were not faster, so the default stays
#: static.
DYNAMIC_CHUNK = int(os.environ.get("BELLMANRL_DYNAMIC_CHUNK", "0"))
#: Below this many (s, a) rows a sweep runs on one thread (thread start-up would dominate).
PARALLEL_MIN_ROWS = 200_000


@numba.njit(cache=True, inline="always")
def _row_dot(indptr, indices, data, V, row):
    # sum_s' P[row, s'] V(s') over the stored entries of one CSR row
    acc = 0.0
    for k in range(indptr[row], indptr[row + 1]):
        acc += data[k] * V[indices[k]]
    return acc


@numba.njit(cache=True, inline="always")
def _state_max(indptr, indices, data, reward, V, gamma, A, s):
    best = -np.inf
    for a in range(A):
        row = s * A + a
        q = reward[row] + gamma * _row_dot(indptr, indices, data, V, row)
        # (the first action is taken as is: a one-action row gives its value, NaN too). A select,
        # not a branch: which action wins is random, and a mispredicted branch stalls the gathers
        best = q if (q > best or a == 0) else best
    return best


@numba.njit(cache=True)
def _optimality_rows(indptr, indices, data, reward, V, gamma, A, V_out, lo, hi):
    # V_out[s] = max_a Q(s, a) for s in [lo, hi); returns the largest change
    m = 0.0
    for s in range(lo, hi):
        best = _state_max(indptr, indices, data, reward, V, gamma, A, s)
        V_out[s] = best
        d = abs(best - V[s])
        m = d if d > m else m
    return m


@numba.njit(parallel=True, cache=True)
def _optimality_sweep(indptr, indices, data, reward, V, gamma, A, V_out, chunk_max, chunk):
    S = V.shape[0]
    for c in numba.prange(chunk_max.shape[0]):
        lo = c * chunk
        chunk_max[c] = _optimality_rows(indptr, indices, data, reward, V, gamma, A, V_out, lo, min(S, lo + chunk))


@numba.njit(cache=True)
def _optimality_sweep_serial(indptr, indices, data, reward, V, gamma, A, V_out):
    return _optimality_rows(indptr, indices, data, reward, V, gamma, A, V_out, 0, V.shape[0])


def optimality_sweep(arr: CSRArrays, V: np.ndarray, gamma: float, V_out: np.ndarray) -> float:
    """One synchronous backup ``V_out = T V`` (max over actions); returns ``||T V - V||_inf``."""
    if arr.n_states * arr.n_actions < PARALLEL_MIN_ROWS:
        return float(_optimality_sweep_serial(arr.indptr, arr.indices, arr.data, arr.reward, V, float(gamma),
                                              arr.n_actions, V_out))
    chunk_max = np.zeros(_n_chunks(arr.n_states))
    with _scheduled(per_row=False):
        _optimality_sweep(arr.indptr, arr.indices, arr.data, arr.reward, V, float(gamma), arr.n_actions, V_out,
                          chunk_max, CHUNK)
    return float(chunk_max.max())


@numba.njit(parallel=True, cache=True)
def _q_values(indptr, indices, data, reward, V, gamma, Q_out):
    n_rows = Q_out.shape[0]
    for row in numba.prange(n_rows):
        Q_out[row] = reward[row] + gamma * _row_dot(indptr, indices, data, V, row)


@numba.njit(cache=True)
def _q_values_serial(indptr, indices, data, reward, V, gamma, Q_out):
    for row in range(Q_out.shape[0]):
        Q_out[row] = reward[row] + gamma * _row_dot(indptr, indices, data, V, row)


def q_values(arr: CSRArrays, V: np.ndarray, gamma: float) -> np.ndarray:
    """``Q(s, a) = r(s, a) + gamma sum_s' P(s'|s,a) V(s')`` as an ``(S, A)`` array."""
    Q = np.empty(arr.n_states * arr.n_actions)
    kernel = _q_values_serial if Q.size < PARALLEL_MIN_ROWS else _q_values
    with _scheduled(per_row=True):
        kernel(arr.indptr, arr.indices, arr.data, arr.reward, np.ascontiguousarray(V, dtype=np.float64), float(gamma), Q)
    return Q.reshape(arr.n_states, arr.n_actions)


@numba.njit(cache=True)
def _gauss_seidel_optimality(indptr, indices, data, reward, V, gamma, A):
    S = V.shape[0]
    m = 0.0
    for s in range(S):
        best = _state_max(indptr, indices, data, reward, V, gamma, A, s)  # reads the values updated so far
        d = abs(best - V[s])
        if d > m:
            m = d
        V[s] = best
    return m


def gauss_seidel_optimality(arr: CSRArrays, V: np.ndarray, gamma: float) -> float:
    """One in-place (Gauss-Seidel) optimality sweep over states in index order.

    Returns the largest change of a value in the sweep.
    """
    return float(_gauss_seidel_optimality(arr.indptr, arr.indices, arr.data, arr.reward, V, float(gamma), arr.n_actions))


# ---------------------------------------------------------------------- policy (A = 1) kernels
@numba.njit(cache=True)
def _policy_row(indptr, indices, data, reward, pi, A, out_indptr, out_indices, out_data, out_reward, s):
    # copy row (s, pi[s]) of the model into row s of the policy's arrays; the room left in a
    # longer slot gets zero-probability transitions to s itself (they add exactly 0 to a product)
    row = s * A + pi[s]
    lo = indptr[row]
    dst = out_indptr[s]
    for k in range(lo, indptr[row + 1]):
        out_indices[dst + k - lo] = indices[k]
        out_data[dst + k - lo] = data[k]
    for k in range(dst + indptr[row + 1] - lo, out_indptr[s + 1]):
        out_indices[k] = s
        out_data[k] = 0.0
    out_reward[s] = reward[row]


@numba.njit(parallel=True, cache=True)
def _policy_rows(indptr, indices, data, reward, pi, A, out_indptr, out_indices, out_data, out_reward):
    for s in numba.prange(pi.shape[0]):
        _policy_row(indptr, indices, data, reward, pi, A, out_indptr, out_indices, out_data, out_reward, s)


@numba.njit(cache=True)
def _policy_rows_serial(indptr, indices, data, reward, pi, A, out_indptr, out_indices, out_data, out_reward):
    for s in range(pi.shape[0]):
        _policy_row(indptr, indices, data, reward, pi, A, out_indptr, out_indices, out_data, out_reward, s)


@numba.njit(cache=True)
def _policy_indptr(indptr, pi, A, out_indptr, padded):
    # row pointers of the policy's rows (a running sum of their lengths, or with padded of the
    # longest row of each state's actions); returns their total and the policy's own rows' total
    out_indptr[0] = 0
    own = 0
    for s in range(pi.shape[0]):
        n = indptr[s * A + pi[s] + 1] - indptr[s * A + pi[s]]
        own += n
        if padded:
            for a in range(A):
                n = max(n, indptr[s * A + a + 1] - indptr[s * A + a])
        out_indptr[s + 1] = out_indptr[s] + n
    return out_indptr[pi.shape[0]], own


@numba.njit(cache=True)
def _changed_rows(indptr, indices, data, reward, pi, prev, A, out_indptr, out_indices, out_data, out_reward, lo, hi):
    # rewrite the rows of states [lo, hi) whose action changed from prev to pi, where the new row
    # fits the state's slot; returns how many changed rows did not fit
    misfits = 0
    for s in range(lo, hi):
        if pi[s] != prev[s]:
            row = s * A + pi[s]
            if indptr[row + 1] - indptr[row] <= out_indptr[s + 1] - out_indptr[s]:
                _policy_row(indptr, indices, data, reward, pi, A, out_indptr, out_indices, out_data, out_reward, s)
            else:
                misfits += 1
    return misfits


@numba.njit(parallel=True, cache=True)
def _update_policy_rows(indptr, indices, data, reward, pi, prev, A, out_indptr, out_indices, out_data, out_reward,
                        chunk_misfits, chunk):
    S = pi.shape[0]
    for c in numba.prange(chunk_misfits.shape[0]):
        lo = c * chunk
        chunk_misfits[c] = _changed_rows(indptr, indices, data, reward, pi, prev, A, out_indptr, out_indices, out_data,
                                         out_reward, lo, min(S, lo + chunk))


#: Padded policy rows (:func:`deterministic_policy_arrays`) may hold at most this many times the
#: policy's own entries.
PADDING_MAX = 1.05


def deterministic_policy_arrays(arr: CSRArrays, policy: np.ndarray, out: CSRArrays | None = None,
                                out_policy: np.ndarray | None = None, padded: bool = False) -> CSRArrays:
    """The rows of a deterministic policy: ``P_pi`` (``S x S`` CSR) and ``r_pi``.

    ``out``, the arrays of an earlier policy of the same model that nothing reads any more, is
    overwritten and returned when its rows have room (policy iteration extracts a policy per
    step: reusing the buffers saves the page faults of 56 MB fresh memory per million states).
    ``out_policy``, the policy whose rows ``out`` holds, lets only the rows of the states whose
    action changed be rewritten, in place where each new row fits the state's slot (else all
    rows are rebuilt): after its first steps policy iteration changes a few thousand of a
    million actions, and this pass then reads two action arrays instead of copying 4M
    transitions (about 2 ms against 30). ``padded`` (for a new build) makes each state's slot
    as long as the longest row of its actions, so that every later policy fits: a random
    model merges repeated successors, its rows have 3 or 4 entries, and without the room a
    change to a longer row rebuilt the whole arrays (4 of 8 extractions at a million states).
    The room holds zero-probability transitions to the state itself, which add exactly 0 to
    the products, the row sums and the reachability of the policy's chain. It is left out when
    it would exceed ``PADDING_MAX`` times the policy's own entries (a model whose actions' rows
    differ much, a reset to every state beside local moves: every product would read the room).
    """
    pi = np.ascontiguousarray(policy, dtype=np.int64)
    S = arr.n_states
    reuse = out is not None and out.n_states == S and out.n_actions == 1
    if reuse and out_policy is not None and out.indptr.shape[0] == S + 1:
        prev = np.ascontiguousarray(out_policy, dtype=np.int64)
        n_chunks = _n_chunks(S)
        misfits = np.zeros(n_chunks, dtype=np.int64)
        if S < PARALLEL_MIN_ROWS:
            misfits[0] = _changed_rows(arr.indptr, arr.indices, arr.data, arr.reward, pi, prev, arr.n_actions,
                                       out.indptr, out.indices, out.data, out.reward, 0, S)
        else:
            with _scheduled(per_row=False):
                _update_policy_rows(arr.indptr, arr.indices, arr.data, arr.reward, pi, prev, arr.n_actions, out.indptr,
                                    out.indices, out.data, out.reward, misfits, CHUNK)
        if not misfits.any():
            return out
    out_indptr = out.indptr if reuse else np.empty(S + 1, dtype=np.int64)
    nnz, own = _policy_indptr(arr.indptr, pi, arr.n_actions, out_indptr, bool(padded))
    if nnz > PADDING_MAX * own:  # the room would slow every product: the policy's own rows
        nnz, own = _policy_indptr(arr.indptr, pi, arr.n_actions, out_indptr, False)
    nnz = int(nnz)
    if reuse and out.indices.shape[0] == nnz:
        out_indices, out_data, out_reward = out.indices, out.data, out.reward
    else:
        out_indices, out_data, out_reward = np.empty(nnz, dtype=np.int32), np.empty(nnz), np.empty(S)
    kernel = _policy_rows_serial if S < PARALLEL_MIN_ROWS else _policy_rows
    with _scheduled(per_row=True):
        kernel(arr.indptr, arr.indices, arr.data, arr.reward, pi, arr.n_actions, out_indptr, out_indices, out_data,
               out_reward)
    if reuse and out_indices is out.indices:
        return out
    return CSRArrays(out_indptr, out_indices, out_data, out_reward, S, 1)


def policy_arrays_from_csr(P_pi: sp.csr_matrix, r_pi: np.ndarray) -> CSRArrays:
    """Wrap a SciPy ``P_pi`` (e.g. of a stochastic policy) and ``r_pi`` for the kernels."""
    P_pi = P_pi.tocsr()
    P_pi.sort_indices()
    return CSRArrays(
        np.ascontiguousarray(P_pi.indptr, dtype=np.int64),
        np.ascontiguousarray(P_pi.indices, dtype=np.int32),
        np.ascontiguousarray(P_pi.data, dtype=np.float64),
        np.ascontiguousarray(r_pi, dtype=np.float64),
        P_pi.shape[0],
        1,
    )


def expectation_sweep(pol: CSRArrays, V: np.ndarray, gamma: float, V_out: np.ndarray) -> float:
    """One synchronous backup ``V_out = r_pi + gamma P_pi V``; returns ``||V_out - V||_inf``.

    The optimality sweep of a model with one action a state (the policy's rows).
    """
    return optimality_sweep(pol, V, gamma, V_out)


def gauss_seidel_expectation(pol: CSRArrays, V: np.ndarray, gamma: float) -> float:
    """One in-place expectation sweep over states in index order; returns the largest change.

    The in-place optimality sweep of a model with one action a state (the policy's rows).
    """
    return gauss_seidel_optimality(pol, V, gamma)


@numba.njit(cache=True, inline="always")
def _operator_row(indptr, indices, data, V, gamma, shift, s):
    # row s of (I - gamma P) (V + shift 1): the shifted values are never materialized, the
    # row's probability mass (which is below 1 where the chain can terminate) is summed on the way
    acc = 0.0
    mass = 0.0
    for k in range(indptr[s], indptr[s + 1]):
        acc += data[k] * V[indices[k]]
        mass += data[k]
    return V[s] + shift - gamma * (acc + shift * mass)


@numba.njit(parallel=True, cache=True)
def _residual_operator(indptr, indices, data, V, gamma, shift, out):
    for s in numba.prange(V.shape[0]):
        out[s] = _operator_row(indptr, indices, data, V, gamma, shift, s)


@numba.njit(cache=True)
def _residual_operator_serial(indptr, indices, data, V, gamma, shift, out):
    for s in range(V.shape[0]):
        out[s] = _operator_row(indptr, indices, data, V, gamma, shift, s)


def apply_I_minus_gamma_P(pol: CSRArrays, V: np.ndarray, gamma: float, shift: float = 0.0,
                          out: np.ndarray | None = None) -> np.ndarray:
    """``(I - gamma P_pi) (V + shift 1)``, the operator of the policy's linear system.

    ``shift`` is GMRES's constant deflation (:func:`krylov.gmres`) applied inside the product,
    so the shifted vector costs no pass of its own; ``out`` (``(S,)`` float64, not ``V``) is
    written and returned when given, so a solver's loop allocates nothing.
    """
    if out is None:
        out = np.empty(pol.n_states)
    V = np.ascontiguousarray(V, dtype=np.float64)
    if pol.n_states < PARALLEL_MIN_ROWS:
        _residual_operator_serial(pol.indptr, pol.indices, pol.data, V, float(gamma), float(shift), out)
    else:
        with _scheduled(per_row=True):
            _residual_operator(pol.indptr, pol.indices, pol.data, V, float(gamma), float(shift), out)
    return out


@numba.njit(cache=True)
def _residual_rows(indptr, indices, data, b, x, gamma, r, lo, hi):
    # r[s] = b[s] - row s of (I - gamma P) x for s in [lo, hi); returns (sum r^2, max |r|, sum r),
    # taken in a second loop over the chunk (in cache), so the gathering loop is the product's own
    for s in range(lo, hi):
        r[s] = b[s] - _operator_row(indptr, indices, data, x, gamma, 0.0, s)
    return _norms_range(r, lo, hi)


@numba.njit(parallel=True, cache=True)
def _residual(indptr, indices, data, b, x, gamma, r, chunk_sq, chunk_max, chunk_sum, chunk):
    n = x.shape[0]
    for c in numba.prange(chunk_sq.shape[0]):
        lo = c * chunk
        chunk_sq[c], chunk_max[c], chunk_sum[c] = _residual_rows(indptr, indices, data, b, x, gamma, r, lo,
                                                                 min(n, lo + chunk))


@numba.njit(cache=True)
def _residual_serial(indptr, indices, data, b, x, gamma, r):
    return _residual_rows(indptr, indices, data, b, x, gamma, r, 0, x.shape[0])


def policy_residual(pol: CSRArrays, x: np.ndarray, gamma: float, b: np.ndarray, out: np.ndarray
                    ) -> tuple[float, float, float]:
    """``out = b - (I - gamma P_pi) x`` and its ``(||.||_2, ||.||_inf, sum)``, in one pass.

    The true residual of a linear solve's iterate with the norms its stopping test and the
    deflation's mean need, so a step of :func:`krylov.richardson` is this pass and one update.
    ``out`` (``(S,)`` float64) must not be ``x`` (its entries are gathered while ``out`` is written).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    n = pol.n_states
    if n < PARALLEL_MIN_ROWS:
        sq, mx, sm = _residual_serial(pol.indptr, pol.indices, pol.data, b, x, float(gamma), out)
        return float(np.sqrt(sq)), float(mx), float(sm)
    k = _n_chunks(n)
    sq, mx, sm = np.zeros(k), np.zeros(k), np.zeros(k)
    with _scheduled(per_row=False):
        _residual(pol.indptr, pol.indices, pol.data, b, x, float(gamma), out, sq, mx, sm, CHUNK)
    return float(np.sqrt(sq.sum())), float(mx.max()), float(sm.sum())


@numba.njit(parallel=True, cache=True)
def _add_shifted(x, r, shift):
    for i in numba.prange(x.shape[0]):
        x[i] += r[i] + shift


@numba.njit(cache=True)
def _add_shifted_serial(x, r, shift):
    for i in range(x.shape[0]):
        x[i] += r[i] + shift


def add_shifted(x: np.ndarray, r: np.ndarray, shift: float) -> None:
    """``x += r + shift`` in place (Numba threads for long vectors)."""
    if x.shape[0] < PARALLEL_MIN_ROWS:
        _add_shifted_serial(x, r, float(shift))
    else:
        _add_shifted(x, r, float(shift))


# ---------------------------------------------------------------------- fused policy improvement
@numba.njit(cache=True, inline="always")
def _improve_state(indptr, indices, data, reward, V, gamma, A, pi_old, atol, pi_new, r0, Q_out, q, s):
    # One pass computes the row of Q into the scratch q (and into Q_out when it is not empty)
    # and its maximum; the choice then keeps the current action if within atol of the maximum,
    # else takes the lowest index within atol (the package's tie rule).
    best = -np.inf
    for a in range(A):
        row = s * A + a
        qa = reward[row] + gamma * _row_dot(indptr, indices, data, V, row)
        q[a] = qa
        best = max(best, qa)  # (qa if qa > best): a branch here, mispredicted at random, stalls the gathers
    if Q_out.shape[0] > 0:
        for a in range(A):
            Q_out[s * A + a] = q[a]
    cur = pi_old[s]
    choice = cur
    if q[cur] < best - atol:
        for a in range(A):
            if q[a] >= best - atol:
                choice = a
                break
    pi_new[s] = choice
    r0[s] = q[choice] - V[s]
    return abs(best - V[s]), choice != cur


@numba.njit(cache=True)
def _improve_rows(indptr, indices, data, reward, V, gamma, A, pi_old, atol, pi_new, r0, Q_out, lo, hi):
    # improve states [lo, hi); returns (largest residual, number of changed actions)
    m = 0.0
    n = 0
    q = np.empty(A)
    for s in range(lo, hi):
        d, ch = _improve_state(indptr, indices, data, reward, V, gamma, A, pi_old, atol, pi_new, r0, Q_out, q, s)
        m = max(m, d)
        n += ch
    return m, n


@numba.njit(parallel=True, cache=True)
def _improve(indptr, indices, data, reward, V, gamma, A, pi_old, atol, pi_new, r0, Q_out, chunk_res, chunk_changed,
             chunk):
    S = V.shape[0]
    for c in numba.prange(chunk_res.shape[0]):
        lo = c * chunk
        chunk_res[c], chunk_changed[c] = _improve_rows(indptr, indices, data, reward, V, gamma, A, pi_old, atol,
                                                       pi_new, r0, Q_out, lo, min(S, lo + chunk))


@numba.njit(cache=True)
def _improve_serial(indptr, indices, data, reward, V, gamma, A, pi_old, atol, pi_new, r0, Q_out, chunk_res,
                    chunk_changed, chunk):
    chunk_res[0], chunk_changed[0] = _improve_rows(indptr, indices, data, reward, V, gamma, A, pi_old, atol, pi_new,
                                                   r0, Q_out, 0, V.shape[0])


def improve(arr: CSRArrays, V: np.ndarray, gamma: float, policy: np.ndarray, atol: float,
            out: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None
            ) -> tuple[np.ndarray, int, float, np.ndarray, np.ndarray | None]:
    """Fused lookahead and greedy improvement of a deterministic policy: one pass over the model.

    Returns ``(new_policy, n_changed, ||T V - V||_inf, r0, Q)`` where ``Q`` is the ``(S, A)``
    lookahead of ``V`` and ``r0 = Q(s, new(s)) - V(s)`` the residual of ``V`` in the new
    policy's linear system (the Krylov solve's warm start). A state keeps its action unless another beats
    it by more than ``atol``; ties go to the lowest index. ``out``: buffers ``(new_policy, r0,
    Q)`` (int64 ``(S,)``, float64 ``(S,)`` and ``(S * A,)``, none of them ``policy``) to write
    instead of fresh arrays, so a solver's loop does not fault in 48 MB per million states a
    step; ``Q`` None there skips writing Q (a third of the pass's cost) and returns None for it.
    """
    S = arr.n_states
    pi_old = np.ascontiguousarray(policy, dtype=np.int64)
    if out is None:
        pi_new, r0, Q = np.empty(S, dtype=np.int64), np.empty(S), np.empty(S * arr.n_actions)
    else:
        pi_new, r0, Q = out
    chunk = CHUNK if S * arr.n_actions >= PARALLEL_MIN_ROWS else max(S, 1)
    n_chunks = max(1, (S + chunk - 1) // chunk)
    chunk_res = np.zeros(n_chunks)
    chunk_changed = np.zeros(n_chunks, dtype=np.int64)
    kernel = _improve if n_chunks > 1 else _improve_serial
    with _scheduled(per_row=False):
        kernel(arr.indptr, arr.indices, arr.data, arr.reward, np.ascontiguousarray(V, dtype=np.float64), float(gamma),
               arr.n_actions, pi_old, float(atol), pi_new, r0, _NO_Q if Q is None else Q, chunk_res, chunk_changed,
               chunk)
    return (pi_new, int(chunk_changed.sum()), float(chunk_res.max()), r0,
            None if Q is None else Q.reshape(S, arr.n_actions))


_NO_Q = np.zeros(0)


# ---------------------------------------------------------------------- Krylov basis products
@numba.njit(parallel=True, cache=True)
def _subtract_combination(B, k, h, w):
    n = w.shape[0]
    for t in numba.prange(n):
        acc = 0.0
        for i in range(k):
            acc += h[i] * B[i, t]
        w[t] -= acc


@numba.njit(cache=True)
def _norms_range(x, lo, hi):
    # (sum of squares, largest magnitude, sum) of x[lo:hi]
    sq = 0.0
    mx = 0.0
    sm = 0.0
    for i in range(lo, hi):
        v = x[i]
        sq += v * v
        sm += v
        a = abs(v)
        if a > mx:
            mx = a
    return sq, mx, sm


@numba.njit(parallel=True, cache=True)
def _norms(x, chunk_sq, chunk_max, chunk_sum, chunk):
    n = x.shape[0]
    for c in numba.prange(chunk_sq.shape[0]):
        lo = c * chunk
        chunk_sq[c], chunk_max[c], chunk_sum[c] = _norms_range(x, lo, min(n, lo + chunk))


@numba.njit(cache=True)
def _norms_serial(x):
    return _norms_range(x, 0, x.shape[0])


def norms(x: np.ndarray) -> tuple[float, float, float]:
    """``(||x||_2, ||x||_inf, sum(x))`` in one pass (Numba threads for long vectors)."""
    n = x.shape[0]
    if n < PARALLEL_MIN_ROWS:
        sq, mx, sm = _norms_serial(x)
        return float(np.sqrt(sq)), float(mx), float(sm)
    k = _n_chunks(n)
    chunk = max(1, (n + k - 1) // k)
    sq, mx, sm = np.zeros(k), np.zeros(k), np.zeros(k)
    with _scheduled(per_row=False):
        _norms(x, sq, mx, sm, chunk)
    return float(np.sqrt(sq.sum())), float(mx.max()), float(sm.sum())


@numba.njit(cache=True)
def _subtract_combination_serial(B, k, h, w):
    for i in range(k):
        c = h[i]
        for t in range(w.shape[0]):
            w[t] -= c * B[i, t]


def subtract_combination(B: np.ndarray, k: int, h: np.ndarray, w: np.ndarray) -> None:
    """``w -= h @ B[:k]`` in place."""
    if w.shape[0] < PARALLEL_MIN_ROWS:
        _subtract_combination_serial(B, k, np.ascontiguousarray(h, dtype=np.float64), w)
        return
    with _scheduled(per_row=True):
        _subtract_combination(B, k, np.ascontiguousarray(h, dtype=np.float64), w)


@numba.njit(cache=True, inline="always")
def _project_chunk(B, k, h, w, subtract, dots, part, c, lo, hi):
    # Entries lo..hi-1: w -= h @ B[:k] (if subtract), then B[:k] @ w (if dots), ||w||^2 and
    # sum(w) into part[c]. The chunk of B the subtraction reads is still in cache for the dots.
    if subtract:
        for i in range(k):
            hc = h[i]
            for t in range(lo, hi):
                w[t] -= hc * B[i, t]
    if dots:
        for i in range(k):
            acc = 0.0
            for t in range(lo, hi):
                acc += B[i, t] * w[t]
            part[c, i] = acc
    sq, _, sm = _norms_range(w, lo, hi)
    part[c, k] = sq
    part[c, k + 1] = sm


@numba.njit(parallel=True, cache=True)
def _project(B, k, h, w, subtract, dots, part, chunk):
    n = w.shape[0]
    for c in numba.prange(part.shape[0]):
        _project_chunk(B, k, h, w, subtract, dots, part, c, c * chunk, min(n, (c + 1) * chunk))


@numba.njit(cache=True)
def _project_serial(B, k, h, w, subtract, dots, part, chunk):
    n = w.shape[0]
    for c in range(part.shape[0]):
        _project_chunk(B, k, h, w, subtract, dots, part, c, c * chunk, min(n, (c + 1) * chunk))


def project(B: np.ndarray, k: int, w: np.ndarray, h: np.ndarray | None = None, dots: bool = True,
            ) -> tuple[np.ndarray, float, float]:
    """One pass of Gram-Schmidt against the rows ``B[:k]``: ``w -= h @ B[:k]`` in place (when ``h``
    is given), then the coefficients ``B[:k] @ w`` (when ``dots``), ``||w||_2`` and ``sum(w)``
    (GMRES's deflation needs the mean of each basis vector).

    Fused so that a GMRES step reads its basis three times (coefficients; subtraction and the
    re-orthogonalization's coefficients; subtraction and the norm) in three parallel regions,
    where separate products read it four times in five regions.
    """
    part = np.zeros((_n_chunks(w.shape[0]), k + 2))
    hv = np.zeros(max(k, 1)) if h is None else np.ascontiguousarray(h, dtype=np.float64)
    if w.shape[0] >= PARALLEL_MIN_ROWS:
        with _scheduled(per_row=False):
            _project(B, k, hv, w, h is not None, dots, part, CHUNK)
    else:
        _project_serial(B, k, hv, w, h is not None, dots, part, CHUNK)
    sums = part.sum(axis=0)
    return sums[:k], float(np.sqrt(sums[k])), float(sums[k + 1])


def warm_up() -> None:
    """Compile (or load from cache) every kernel on a two-state model."""
    arr = CSRArrays(
        np.array([0, 1, 2, 3, 4], dtype=np.int64),
        np.array([0, 1, 1, 0], dtype=np.int32),
        np.ones(4),
        np.zeros(4),
        2,
        2,
    )
    V = np.zeros(2)
    out = np.empty(2)
    optimality_sweep(arr, V, 0.5, out)
    q_values(arr, V, 0.5)
    gauss_seidel_optimality(arr, V.copy(), 0.5)
    pol = deterministic_policy_arrays(arr, np.array([0, 1]))
    deterministic_policy_arrays(arr, np.array([1, 1]), out=deterministic_policy_arrays(arr, np.array([0, 1])),
                                out_policy=np.array([0, 1]))
    expectation_sweep(pol, V, 0.5, out)
    gauss_seidel_expectation(pol, V.copy(), 0.5)
    apply_I_minus_gamma_P(pol, V, 0.5)
    improve(arr, V, 0.5, np.array([0, 1]), 1e-12)
    improve(arr, V, 0.5, np.array([0, 1]), 1e-12, out=(np.empty(2, dtype=np.int64), np.empty(2), None))
    norms(V)
    project(np.ones((2, 2)), 1, V.copy(), np.ones(1))
    apply_I_minus_gamma_P(pol, V, 0.5, 1.0, out)
    policy_residual(pol, V, 0.5, pol.reward, out)
    add_shifted(V.copy(), out, 1.0)
