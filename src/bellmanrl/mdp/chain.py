"""Markov chains and Markov reward processes: the model before actions enter.

A :class:`MarkovChain` holds a row-stochastic matrix ``P[i, j] = P(X_{t+1} = j | X_t = i)``,
validated like :class:`~bellmanrl.mdp.TabularMDP`. It propagates distributions
(``pi_k = pi_0 P^k``), finds the stationary distribution and samples trajectories with
an explicit generator. A :class:`MarkovRewardProcess` adds a reward per state and a
discount, and computes values by a linear solve and by iteration.

Stationary distributions
------------------------
``pi P = pi`` with ``sum(pi) = 1`` has exactly one solution when the chain has exactly one
closed communicating class (every stationary distribution lives on the closed classes).
:meth:`MarkovChain.stationary` always returns a :class:`Stationary` result: ``unique`` says
whether the distribution is unique; when it is not (a reducible chain with two or more
closed classes), ``distribution`` is ``None`` and ``per_class`` holds the stationary
distribution of each closed class -- every stationary distribution is a mixture of them.
``period`` tells whether ``pi_k`` converges at all (it does from every start only when
the closed class is aperiodic, period 1).

Each closed class is solved by Grassmann-Taksar-Heyman elimination (:func:`gth_stationary`;
Grassmann, Taksar & Heyman 1985), a Gaussian elimination that never subtracts: its pivots
are sums of off-diagonal probabilities, so weakly coupled classes (couplings of 1e-9 or
1e-12 between two halves) keep full relative accuracy where replacing one row of
``(P - I)^T`` and solving returns garbage. Large sparse chains use
:func:`iterative_stationary` (power iteration on the lazy chain ``(I + P) / 2`` with the
residual checked on the returned vector). Either way the result reports the residual
``||pi P - pi||_1`` of what it returns, and whether ``P`` is doubly stochastic (columns
summing to one too), in which case the uniform distribution is stationary.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from bellmanrl.errors import ConvergenceError, ModelError, ProbabilityError, ShapeError, StochasticError
from bellmanrl.mdp.model import (
    DEFAULT_ATOL,
    validate_atol,
    validate_distribution,
    validate_gamma,
    validate_labels,
    validate_sparse_structure,
)
from bellmanrl.resources import check_memory

__all__ = [
    "MarkovChain",
    "MarkovRewardProcess",
    "closed_classes",
    "MRPValue",
    "Stationary",
    "gth_stationary",
    "is_doubly_stochastic",
    "iterative_stationary",
]

#: Methods of :meth:`MarkovChain.stationary` (besides "auto").
STATIONARY_METHODS = ("gth", "iterative")
#: Closed classes of a sparse chain up to this size are still solved by (dense) GTH elimination.
GTH_MAX_STATES = 2000


@dataclass(frozen=True)
class Stationary:
    """The stationary distribution(s) of a chain.

    Attributes
    ----------
    distribution : numpy.ndarray or None
        The unique stationary distribution, or ``None`` when it is not unique.
    unique : bool
        True when the chain has exactly one closed communicating class.
    closed_classes : list of list of int
        The closed (recurrent) communicating classes, each a sorted list of states.
    per_class : list of numpy.ndarray
        For each closed class, the stationary distribution supported on it (length ``S``).
    periods : list of int
        Period of each closed class (1 = aperiodic: ``pi_k`` converges to it).
    residual : float
        ``max over closed classes of ||pi P - pi||_1``, computed on the returned vectors.
    doubly_stochastic : bool
        True when the columns of ``P`` also sum to one (within ``1e-12``): then the uniform
        distribution is stationary (the unique one when the chain is irreducible).
    method : str
        ``"gth"`` (exact elimination) or ``"iterative"``.
    """

    distribution: np.ndarray | None
    unique: bool
    closed_classes: list[list[int]]
    per_class: list[np.ndarray]
    periods: list[int]
    residual: float = 0.0
    doubly_stochastic: bool = False
    method: str = "gth"


def gth_stationary(P: np.ndarray) -> np.ndarray:
    """Stationary distribution of an irreducible stochastic matrix by GTH elimination.

    Grassmann, Taksar & Heyman (1985): eliminate states ``n-1, ..., 1`` in turn; the pivot
    of state ``k`` is the sum of its remaining off-diagonal probabilities (never ``1 - p_kk``),
    so no subtraction happens and every entry keeps its relative accuracy. Back substitution
    then builds the unnormalised ``pi`` from ``pi_0 = 1``. ``O(n^3)`` time, ``O(n^2)`` memory.

    Raises
    ------
    ModelError
        When a pivot is zero: the matrix is not irreducible.
    """
    A = np.array(P, dtype=np.float64)
    n = A.shape[0]
    for k in range(n - 1, 0, -1):
        pivot = A[k, :k].sum()
        if pivot <= 0.0:
            raise ModelError(f"GTH elimination: state {k} leads nowhere among states 0..{k - 1}; the class is not irreducible")
        A[:k, k] /= pivot
        A[:k, :k] += np.outer(A[:k, k], A[k, :k])
    x = np.zeros(n)
    x[0] = 1.0
    for k in range(1, n):
        x[k] = x[:k] @ A[:k, k]
    return x / x.sum()


def iterative_stationary(P: Any, tol: float = 1e-12, max_iter: int = 1_000_000,
                         x0: np.ndarray | None = None,
                         callback: Callable[[int, float], None] | None = None) -> tuple[np.ndarray, float, int, bool]:
    """Stationary distribution of an irreducible (sparse) chain by power iteration on ``(I + P) / 2``.

    The lazy chain has the same stationary distribution and is aperiodic, so the iteration
    converges for every irreducible ``P``; its speed is set by the second eigenvalue, so
    weakly coupled chains converge slowly (use :func:`gth_stationary` when ``P`` fits in
    memory dense). The residual ``||x P - x||_1`` is computed on the returned vector: that
    is the certificate, and ``converged`` says whether it fell below ``tol``. ``callback(k,
    residual)`` is told each residual measured (every tenth iteration), for progress reports.

    Returns
    -------
    (pi, residual, iterations, converged)
    """
    Pc = sp.csr_matrix(P, dtype=np.float64)
    PT = Pc.T.tocsr()
    n = Pc.shape[0]
    x = np.full(n, 1.0 / n) if x0 is None else np.asarray(x0, dtype=np.float64) / np.sum(x0)
    residual = math.inf
    k = 0
    for k in range(1, int(max_iter) + 1):
        y = PT @ x
        if k % 10 == 0 or k == 1:
            residual = float(np.abs(y - x).sum())
            if callback is not None:
                callback(k, residual)
            if residual < tol:
                return x, residual, k, True
        x = 0.5 * (x + y)
        x /= x.sum()
    residual = float(np.abs(PT @ x - x).sum())
    return x, residual, k, residual < tol


def is_doubly_stochastic(P: Any, atol: float = 1e-12) -> bool:
    """Whether the columns of the row-stochastic ``P`` also sum to one (then uniform is stationary)."""
    cols = np.asarray(P.sum(axis=0)).ravel()
    return bool(np.all(np.abs(cols - 1.0) <= atol))


#: Dense chains up to this many states take ``pi_0 P^k`` by repeated squaring.
SQUARING_STATES = 512


def _steps(steps: Any) -> int:
    """A step count as a non-negative int (``ModelError`` otherwise)."""
    if isinstance(steps, (bool, np.bool_)) or not isinstance(steps, (int, np.integer)):
        if not (isinstance(steps, (float, np.floating)) and float(steps).is_integer()):
            raise ModelError(f"steps must be a whole number >= 0, got {steps!r}")
    k = int(steps)
    if k < 0:
        raise ModelError(f"steps must be >= 0, got {steps}")
    return k


def _validate_sparse_stochastic(P: Any, atol: float, labels: Sequence[str]) -> sp.csr_matrix:
    validate_sparse_structure(P, "transition matrix")
    P = sp.csr_matrix(P, dtype=np.float64)
    P.sum_duplicates()
    P.sort_indices()
    if P.shape[0] != P.shape[1] or P.shape[0] == 0:
        raise ShapeError(f"transition matrix must be square (S, S), got shape {P.shape}")
    bad = ~np.isfinite(P.data) | (P.data < 0)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        i = int(np.searchsorted(P.indptr, k, side="right") - 1)
        j = int(P.indices[k])
        raise ProbabilityError(f"P({labels[j]} | {labels[i]}) = P[{i}, {j}] = {P.data[k]} is not a probability")
    sums = np.asarray(P.sum(axis=1)).ravel()
    off = np.abs(sums - 1.0) > atol
    if off.any():
        i = int(np.flatnonzero(off)[0])
        raise StochasticError(f"row {i} ({labels[i]}) of the transition matrix sums to {sums[i]:.12g}, not 1 (tolerance {atol:g})")
    return P


def closed_classes(P: Any) -> list[np.ndarray]:
    """The closed communicating classes of the directed graph of ``P > 0`` (dense or sparse, square).

    A strongly connected component is closed when no edge leaves it; every stationary
    distribution lives on these, and a chain (or a policy's chain) with more than one of them
    is not unichain.
    """
    from scipy.sparse.csgraph import connected_components  # here: it imports scipy.sparse.linalg

    G = sp.csr_matrix(P)
    G.eliminate_zeros()
    n, labels = connected_components(G, directed=True, connection="strong")
    src, dst = G.nonzero()
    leaves = np.zeros(n, dtype=bool)
    leaves[labels[src][labels[src] != labels[dst]]] = True
    return [np.flatnonzero(labels == c) for c in range(n) if not leaves[c]]


def _validate_stochastic(P: Any, atol: float, labels: Sequence[str]) -> np.ndarray:
    try:
        P = np.array(P, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ShapeError(f"transition matrix must be numeric: {exc}") from None
    if P.ndim != 2 or P.shape[0] != P.shape[1] or P.shape[0] == 0:
        raise ShapeError(f"transition matrix must be square (S, S), got shape {P.shape}")
    bad = ~np.isfinite(P) | (P < 0)
    if bad.any():
        i, j = (int(x[0]) for x in np.nonzero(bad))
        raise ProbabilityError(f"P({labels[j]} | {labels[i]}) = P[{i}, {j}] = {P[i, j]} is not a probability")
    sums = P.sum(axis=1)
    off = np.abs(sums - 1.0) > atol
    if off.any():
        i = int(np.flatnonzero(off)[0])
        raise StochasticError(f"row {i} ({labels[i]}) of the transition matrix sums to {sums[i]:.12g}, not 1 (tolerance {atol:g})")
    return P


def _period(P: sp.csr_matrix, states: list[int]) -> int:
    """Period of a closed class: gcd of ``level(i) + 1 - level(j)`` over its edges (BFS levels)."""
    level = {states[0]: 0}
    queue = [states[0]]
    inside = set(states)
    g = 0
    while queue:
        i = queue.pop(0)
        lo, hi = P.indptr[i], P.indptr[i + 1]
        for j in P.indices[lo:hi][P.data[lo:hi] > 0]:
            j = int(j)
            if j not in inside:
                continue
            if j not in level:
                level[j] = level[i] + 1
                queue.append(j)
            else:
                g = math.gcd(g, level[i] + 1 - level[j])
    return abs(g) or 1


class MarkovChain:
    """A finite, time-homogeneous Markov chain.

    Parameters
    ----------
    P : array_like or scipy.sparse matrix
        ``(S, S)`` row-stochastic matrix, ``P[i, j] = P(next = j | now = i)``. A sparse matrix
        is kept sparse (CSR): distributions, classes, sampling and the iterative stationary
        solver then never densify it.
    state_labels : sequence of str, optional
    name : str, optional
    atol : float
        Tolerance for a row to sum to one.

    Raises
    ------
    ShapeError, ProbabilityError, StochasticError
        Naming the offending row (and entry).
    """

    def __init__(self, P: Any, state_labels: Sequence[str] | None = None, name: str | None = None,
                 atol: float = DEFAULT_ATOL) -> None:
        try:
            n = P.shape[0] if sp.issparse(P) else len(P)
        except TypeError:
            n = 0
        atol = validate_atol(atol)
        self.state_labels = validate_labels(state_labels, n, "state")
        self.is_sparse = bool(sp.issparse(P))
        if self.is_sparse:
            self.P = _validate_sparse_stochastic(P, atol, self.state_labels)
        else:
            self.P = _validate_stochastic(P, atol, self.state_labels)
            self.P.setflags(write=False)
        self._csr = self.P if self.is_sparse else sp.csr_matrix(self.P)
        self.name = name

    @property
    def n_states(self) -> int:
        """Number of states."""
        return int(self.P.shape[0])

    def index(self, state: int | str) -> int:
        """A state's index from its index or label."""
        if isinstance(state, str) and state in self.state_labels:
            return self.state_labels.index(state)
        try:
            i = int(state)
        except (TypeError, ValueError):
            raise ModelError(f"unknown state {state!r}; states are {', '.join(self.state_labels)}") from None
        if not 0 <= i < self.n_states:
            raise ModelError(f"state {i} is out of range 0..{self.n_states - 1}")
        return i

    def initial_distribution(self, initial: Any = None) -> np.ndarray:
        """A validated distribution: ``None`` is uniform, a state (index or label) is a point mass."""
        S = self.n_states
        if initial is None:
            return np.full(S, 1.0 / S)
        if isinstance(initial, (str, int, np.integer)):
            d = np.zeros(S)
            d[self.index(initial)] = 1.0
            return d
        return validate_distribution(initial, S, size_note=f"the chain has {S} states", atol=1e-8,
                                     state_name=lambda i: f"state {i} ({self.state_labels[i]})")

    def distribution(self, initial: Any = None, steps: int = 1,
                     callback: Callable[[int], None] | None = None) -> np.ndarray:
        """The state distribution after ``steps`` steps, ``pi_k = pi_0 P^k``, without the history.

        A small dense chain takes ``P^k`` by repeated squaring (``log2 k`` products); a large or
        sparse one streams ``pi_{t+1} = pi_t P`` in place, stopping early once ``pi_t`` is a fixed
        point (every later ``pi`` is the same), so memory stays one vector whatever ``k`` is.
        ``callback(t)`` is told each step ``t`` done on the streaming path, for progress reports.
        """
        k = _steps(steps)
        pi = self.initial_distribution(initial)
        if not self.is_sparse and self.n_states <= SQUARING_STATES:
            M = np.array(self.P)
            while k:
                if k & 1:
                    pi = pi @ M
                k >>= 1
                if k:
                    M = M @ M
            return pi
        for t in range(k):
            nxt = pi @ self.P
            if np.array_equal(nxt, pi):
                break
            pi = nxt
            if callback is not None:
                callback(t + 1)
        return np.asarray(pi)

    def distributions(self, initial: Any = None, steps: int = 1) -> np.ndarray:
        """``(steps + 1, S)`` array of ``pi_0, pi_1, ..., pi_k`` (row ``k`` is ``pi_0 P^k``).

        Keeps the whole history: a request larger than the available memory is refused with
        :class:`~bellmanrl.errors.ResourceLimitError`; :meth:`distribution` needs only ``pi_k``.
        """
        k = _steps(steps)
        check_memory(8.0 * (k + 1) * self.n_states, f"the history of {k} steps of a {self.n_states}-state chain")
        out = np.empty((k + 1, self.n_states))
        out[0] = self.initial_distribution(initial)
        for t in range(k):
            out[t + 1] = out[t] @ self.P
        return out

    def classes(self) -> tuple[list[list[int]], list[bool]]:
        """Communicating classes (sorted lists of states) and whether each is closed."""
        from scipy.sparse.csgraph import connected_components

        G = self._csr.copy()
        G.eliminate_zeros()
        n, labels = connected_components(G, directed=True, connection="strong")
        shut = {int(c[0]) for c in closed_classes(G)}
        groups = [sorted(np.flatnonzero(labels == c).tolist()) for c in range(n)]
        groups.sort(key=lambda g: g[0])
        return groups, [g[0] in shut for g in groups]

    def is_irreducible(self) -> bool:
        """Whether every state reaches every other (one communicating class)."""
        return len(self.classes()[0]) == 1

    def stationary(self, method: str = "auto", tol: float = 1e-12, max_iter: int = 1_000_000,
                   callback: Callable[[int, float], None] | None = None) -> Stationary:
        """Stationary distribution(s): solve ``pi P = pi``, ``sum(pi) = 1`` on each closed class.

        The distribution is unique exactly when there is one closed class; see the module
        docstring for what is returned otherwise.

        Parameters
        ----------
        method : {"auto", "gth", "iterative"}
            GTH elimination (exact up to rounding, for chains that fit dense) or power
            iteration on the lazy chain (:func:`iterative_stationary`); ``"auto"`` is GTH for a
            dense chain and for closed classes of up to ``GTH_MAX_STATES`` states of a sparse
            one, iterative beyond.
        tol, max_iter : float, int
            Residual target and budget of ``"iterative"``.
        callback : callable, optional
            ``callback(k, residual)`` during ``"iterative"`` solves, for progress reports.

        Raises
        ------
        ConvergenceError
            When ``"iterative"`` does not reach ``tol`` within ``max_iter`` steps.
        """
        if method not in ("auto", *STATIONARY_METHODS):
            raise ModelError(f"stationary method must be one of auto, {', '.join(STATIONARY_METHODS)}; got {method!r}")
        groups, closed = self.classes()
        shut = [g for g, c in zip(groups, closed) if c]
        per_class, periods, residual, used = [], [], 0.0, set()
        for g in shut:
            Pc = self._csr[g][:, g]
            how = method
            if how == "auto":
                how = "gth" if not self.is_sparse or len(g) <= GTH_MAX_STATES else "iterative"
            if how == "gth":
                pc = gth_stationary(Pc.toarray())
            else:
                pc, res, k, ok = iterative_stationary(Pc, tol=tol, max_iter=max_iter, callback=callback)
                if not ok:
                    raise ConvergenceError(f"power iteration on the closed class {g[:10]} did not reach "
                                           f"||pi P - pi||_1 < {tol:g} in {k} steps (residual {res:.3g})")
            used.add(how)
            residual = max(residual, float(np.abs(Pc.T @ pc - pc).sum()))
            pi = np.zeros(self.n_states)
            pi[g] = pc
            per_class.append(pi)
            periods.append(_period(self._csr, g))
        unique = len(shut) == 1
        return Stationary(per_class[0] if unique else None, unique, shut, per_class, periods,
                          residual=residual, doubly_stochastic=is_doubly_stochastic(self.P),
                          method="+".join(sorted(used)))

    def stationary_distribution(self) -> np.ndarray:
        """The unique stationary distribution; raises :class:`ModelError` naming the closed classes if not unique."""
        st = self.stationary()
        if not st.unique:
            names = ["{" + ", ".join(self.state_labels[i] for i in g) + "}" for g in st.closed_classes]
            raise ModelError(f"the stationary distribution is not unique: {len(names)} closed classes {' '.join(names)}")
        return st.distribution

    def sample(self, steps: int, rng: np.random.Generator, start: Any = None) -> np.ndarray:
        """A trajectory ``x_0, ..., x_steps`` (``steps + 1`` states); ``x_0`` drawn from ``start``."""
        if not isinstance(rng, np.random.Generator):
            raise ModelError("sample needs an explicit numpy.random.Generator (np.random.default_rng(seed))")
        P = self._csr
        # running sums of each row's probabilities, once: row i spans indptr[i]:indptr[i+1]
        total = np.cumsum(P.data)
        row_start = np.repeat(np.r_[0.0, total][P.indptr[:-1]], np.diff(P.indptr))
        cum = total - row_start
        steps = _steps(steps)
        check_memory(24.0 * (steps + 1), f"a trajectory of {steps} steps")
        init = np.cumsum(self.initial_distribution(start))
        init[-1] = 1.0
        u = rng.random(int(steps) + 1)
        out = np.empty(int(steps) + 1, dtype=np.int64)
        out[0] = min(int(np.searchsorted(init, u[0], side="right")), self.n_states - 1)
        for t in range(1, out.size):
            lo, hi = P.indptr[out[t - 1]], P.indptr[out[t - 1] + 1]
            k = lo + int(np.searchsorted(cum[lo:hi], u[t] * cum[hi - 1], side="right"))
            out[t] = P.indices[min(k, hi - 1)]
        return out

    def with_rewards(self, rewards: Any, gamma: float) -> "MarkovRewardProcess":
        """The Markov reward process of this chain with per-state ``rewards`` and discount ``gamma``."""
        return MarkovRewardProcess(self.P, rewards, gamma, state_labels=self.state_labels, name=self.name)

    def __repr__(self) -> str:
        nm = f" {self.name!r}" if self.name else ""
        return f"MarkovChain{nm}(S={self.n_states}, states={list(self.state_labels)})"


@dataclass(frozen=True)
class MRPValue:
    """Result of iterative evaluation of a Markov reward process."""

    values: np.ndarray
    iterations: int
    residual: float
    converged: bool


class MarkovRewardProcess(MarkovChain):
    """A Markov chain with rewards: ``v = r + gamma P v`` (Sutton & Barto eq. 3.14 without actions).

    Parameters
    ----------
    P : array_like
        ``(S, S)`` row-stochastic matrix.
    rewards : array_like
        ``(S,)`` expected reward received on leaving each state, or ``(S, S)`` rewards
        ``R[i, j]`` of the transition ``i -> j`` (reduced to ``r_i = sum_j P[i, j] R[i, j]``).
    gamma : float
        Discount in [0, 1].
    terminal : sequence of int, optional
        Absorbing states with value 0 (their rows and rewards are ignored), so ``gamma = 1``
        works for episodic processes.
    """

    def __init__(self, P: Any, rewards: Any, gamma: float, *, terminal: Sequence[int] | None = None,
                 state_labels: Sequence[str] | None = None, name: str | None = None, atol: float = DEFAULT_ATOL) -> None:
        super().__init__(P.toarray() if sp.issparse(P) else P, state_labels, name, atol)
        self.gamma = validate_gamma(gamma)
        R = np.asarray(rewards, dtype=np.float64)
        S = self.n_states
        if R.shape == (S, S):
            r = (self.P * R).sum(axis=1)
        elif R.shape == (S,):
            r = R.copy()
        else:
            raise ShapeError(f"rewards must have shape ({S},) or ({S}, {S}), got {R.shape}")
        if not np.all(np.isfinite(r)):
            from bellmanrl.errors import RewardError

            i = int(np.flatnonzero(~np.isfinite(r))[0])
            raise RewardError(f"reward of state {i} ({self.state_labels[i]}) is {r[i]}")
        self.terminal = np.zeros(S, dtype=bool)
        if terminal is not None:
            self.terminal[[self.index(t) for t in terminal]] = True
        r[self.terminal] = 0.0
        self.r = r
        self._P_eff = self.P.copy()
        self._P_eff[self.terminal] = 0.0  # terminal: value 0, nothing flows out

    def value(self) -> np.ndarray:
        """Values by the linear solve ``(I - gamma P) v = r``.

        Raises
        ------
        ModelError
            When ``I - gamma P`` is singular (``gamma = 1`` on a process that never terminates).
        """
        A = np.eye(self.n_states) - self.gamma * self._P_eff
        try:
            v = np.linalg.solve(A, self.r)
        except np.linalg.LinAlgError:
            raise ModelError(
                "I - gamma P is singular: with gamma = 1 the process must reach a terminal state from every state"
            ) from None
        if not np.all(np.isfinite(v)) or np.linalg.cond(A) > 1e12:
            raise ModelError("I - gamma P is (nearly) singular: use gamma < 1 or mark terminal states")
        return v

    def value_iteration(self, theta: float = 1e-10, max_iterations: int = 100_000, v0: Any = None) -> MRPValue:
        """Values by iterating ``v_{k+1} = r + gamma P v_k`` until ``max |v_{k+1} - v_k| < theta``.

        Raises
        ------
        ConvergenceError
            When ``max_iterations`` sweeps do not reach ``theta`` (e.g. gamma = 1 without termination).
        """
        v = np.zeros(self.n_states) if v0 is None else np.asarray(v0, dtype=np.float64).copy()
        residual = math.inf
        for k in range(1, int(max_iterations) + 1):
            v_new = self.r + self.gamma * (self._P_eff @ v)
            residual = float(np.max(np.abs(v_new - v)))
            v = v_new
            if residual < theta:
                return MRPValue(v, k, residual, True)
        raise ConvergenceError(
            f"MRP value iteration did not reach theta={theta:g} in {max_iterations} iterations (residual {residual:.3g})"
        )
