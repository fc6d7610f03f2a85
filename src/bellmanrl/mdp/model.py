"""The validated tabular Markov decision process shared by planning and simulation.

One object holds the exact model of a finite problem: transition probabilities
P(s'|s,a), rewards R(s,a,s'), the discount, terminal states and the initial-state
distribution. Solvers read its vectorized Bellman operators; environments and
compiled learners sample their steps from the very same arrays, so planning and
simulation can never disagree.

Conventions
-----------
- States and actions are integers ``0..S-1`` and ``0..A-1``; optional labels name them.
- Transitions are stored once as a SciPy CSR matrix with ``S * A`` rows (row ``s * A + a``)
  and ``S`` columns, with the reward of every stored transition aligned to ``data``.
  Small models also keep dense ``(S, A, S)`` arrays (``sparse=False``).
- A terminal state has value 0: the Bellman operators treat its row as absorbing with
  no reward and give it value 0 as a successor, whatever row it was given (so
  Gymnasium's self-loops work). Rewards for reaching it sit on the incoming transition.
  A terminal state with a non-zero outgoing reward is rejected.
- ``R(s)`` given as a vector is the reward received on *leaving* ``s`` (any action, any
  successor); ``R(s, a)`` the reward of taking ``a`` in ``s``.

Two conventions for terminal states
-----------------------------------
The default above (terminal value 0, the reward on the incoming transition) is Sutton &
Barto's. Russell & Norvig's *utility convention* holds a terminal state at a fixed utility
``U(s)`` (for their 4x3 world, its reward +1 or -1) and discounts reaching it like any other
move: ``Q(s, a) = r(s, a) + gamma sum_s' P(s'|s,a) V(s')`` with ``V(s') = U(s')`` for a
terminal ``s'``. Pass ``terminal_values`` to get it. The model folds ``gamma U(s')`` into the
reward of every transition into ``s'`` (``reward_data`` includes it, so sampled episodes
return exactly what the solvers compute; :meth:`with_gamma` refolds it), and
:meth:`values_with_terminals` puts ``U`` back on the terminal states for display. Value
iteration then starts from ``V_0 = 0`` everywhere and its first backup sets ``V_1 = U`` on the
terminal states, as Russell & Norvig's ``U_1 = R`` does, so its ``v_k`` are the book's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from bellmanrl.mdp.layout import GridLayout
from bellmanrl.errors import (
    DiscountError,
    ModelError,
    ProbabilityError,
    RewardError,
    ShapeError,
    StochasticError,
    TerminalRewardError,
)
from bellmanrl.validation import need

#: Rows whose probabilities differ from 1 by more than this are rejected.
DEFAULT_ATOL = 1e-8
#: Dense models above this many (s, a, s') entries are stored sparse by ``sparse="auto"``.
AUTO_SPARSE_ENTRIES = 2_000_000


#: The largest ``atol`` accepted: a looser tolerance would let rows summing to 0.5 through.
MAX_ATOL = 1e-3


def validate_distribution(initial: Any, n_states: int, *, size_note: str, state_name: Callable[[int], str],
                          atol: float = DEFAULT_ATOL) -> np.ndarray:
    """``initial`` as a probability vector over ``n_states`` states (a model's or a chain's start).

    Raises :class:`ShapeError` (not numbers, wrong length: the message ends with ``size_note``),
    :class:`ProbabilityError` (a negative or non-finite entry, its state named by ``state_name``)
    or :class:`StochasticError` (a sum off 1 by more than ``atol``).
    """
    S = n_states
    try:
        d = np.asarray(initial, dtype=np.float64).ravel()
    except (TypeError, ValueError, OverflowError):
        raise ShapeError(f"initial distribution must be {S} numbers, got {str(initial)[:80]}") from None
    need(d.shape == (S,), f"initial distribution has {d.size} entries, {size_note}", ShapeError)
    bad = ~np.isfinite(d) | (d < 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ProbabilityError(f"initial probability of {state_name(i)} is {d[i]}")
    need(abs(d.sum() - 1.0) <= atol, f"initial distribution sums to {d.sum():.12g}, not 1", StochasticError)
    return d


def validate_gamma(gamma: float) -> float:
    """Return ``gamma`` as a float, raising :class:`DiscountError` unless it is a number in [0, 1].

    A string (``"0.9"``) or a boolean (``true``) is refused rather than converted: a model
    file that says ``gamma = "0.9"`` or ``gamma = true`` is more likely wrong than meant.
    """
    if isinstance(gamma, (str, bytes, bool, np.bool_)) or (isinstance(gamma, np.ndarray) and gamma.dtype.kind not in "iuf"):
        raise DiscountError(f"discount gamma must be a number in [0, 1], got {gamma!r}")
    try:
        g = float(gamma)
    except (TypeError, ValueError, OverflowError):
        raise DiscountError(f"discount gamma must be a number in [0, 1], got {gamma!r}") from None
    if not (0.0 <= g <= 1.0):  # also rejects NaN
        raise DiscountError(f"discount gamma must lie in [0, 1], got {g}")
    return g


def validate_atol(atol: Any) -> float:
    """``atol`` as a float in ``[0, MAX_ATOL]``: a tolerance is a rounding allowance, not a licence."""
    if isinstance(atol, (str, bytes, bool, np.bool_)):
        raise ModelError(f"atol must be a number in [0, {MAX_ATOL:g}], got {atol!r}")
    try:
        tol = float(atol)
    except (TypeError, ValueError, OverflowError):
        raise ModelError(f"atol must be a number in [0, {MAX_ATOL:g}], got {atol!r}") from None
    if not 0.0 <= tol <= MAX_ATOL:
        raise ModelError(f"atol must lie in [0, {MAX_ATOL:g}] (rows must sum to one up to rounding), got {tol:g}")
    return tol


def _integer_array(x: Any, what: str) -> np.ndarray:
    arr = np.asarray(x)
    if arr.ndim != 1 or arr.dtype.kind not in "iu":
        raise ShapeError(f"{what} must be a 1-d array of integers, got {arr.ndim}-d {arr.dtype}")
    return arr


def validate_csr_arrays(indptr: Any, indices: Any, data: Any, shape: tuple[int, int], what: str = "P") -> None:
    """Check raw CSR arrays before SciPy or a compiled kernel touches them.

    ``indptr`` must be integer, 1-d, of ``rows + 1`` entries, start at 0, never decrease and end
    within ``indices``; ``indices`` integer, 1-d, within ``0..cols-1``; ``data`` numeric
    (integer, float or boolean), 1-d, as long as ``indices``. A crafted matrix that breaks any
    of these would make compiled code read or write out of bounds (a segmentation fault or
    ``double free``), so each is a :class:`ShapeError` naming the array.
    """
    rows, cols = (int(n) for n in shape)
    if rows < 0 or cols < 0:
        raise ShapeError(f"{what} has a negative shape {shape}")
    indptr = _integer_array(indptr, f"{what}: indptr")
    indices = _integer_array(indices, f"{what}: indices")
    data = np.asarray(data)
    if data.ndim != 1 or data.dtype.kind not in "biuf":
        raise ShapeError(f"{what}: data must be a 1-d numeric array, got {data.ndim}-d {data.dtype}")
    if indptr.size != rows + 1:
        raise ShapeError(f"{what}: indptr has {indptr.size} entries, expected rows + 1 = {rows + 1}")
    if data.size != indices.size:
        raise ShapeError(f"{what}: data has {data.size} entries but indices {indices.size}")
    if indptr[0] != 0:
        raise ShapeError(f"{what}: indptr must start at 0, got {indptr[0]}")
    steps = np.diff(indptr)
    if (steps < 0).any():
        r = int(np.flatnonzero(steps < 0)[0])
        raise ShapeError(f"{what}: indptr decreases at row {r} ({indptr[r]} -> {indptr[r + 1]})")
    if indptr[-1] > indices.size:
        raise ShapeError(f"{what}: indptr ends at {indptr[-1]}, past the {indices.size} stored entries")
    used = indices[: int(indptr[-1])]
    if used.size and (used.min() < 0 or used.max() >= cols):
        bad = used[(used < 0) | (used >= cols)][0]
        raise ShapeError(f"{what}: column index {bad} is outside 0..{cols - 1}")


def validate_sparse_structure(M: Any, what: str = "P") -> None:
    """Check a SciPy sparse matrix's index arrays (CSR, CSC, BSR or COO) with :func:`validate_csr_arrays`.

    Formats without index arrays (DOK, LIL, DIA) are built by SciPy's own checked Python code.
    """
    shape = tuple(int(n) for n in M.shape)
    if len(shape) != 2:
        raise ShapeError(f"{what} must be a 2-d matrix, got shape {shape}")
    fmt = M.format
    if fmt == "csr":
        validate_csr_arrays(M.indptr, M.indices, M.data, shape, what)
    elif fmt == "csc":
        validate_csr_arrays(M.indptr, M.indices, M.data, shape[::-1], what)
    elif fmt == "bsr":
        R, C = M.blocksize
        blocks = np.asarray(M.data)
        if blocks.ndim != 3 or blocks.shape[1:] != (R, C):
            raise ShapeError(f"{what}: BSR data must have shape (nnz, {R}, {C}), got {blocks.shape}")
        validate_csr_arrays(M.indptr, M.indices, np.zeros(blocks.shape[0], dtype=blocks.dtype), (shape[0] // R, shape[1] // C), what)
    elif fmt == "coo":
        coords = [_integer_array(c, f"{what}: coordinates") for c in M.coords] if hasattr(M, "coords") else \
            [_integer_array(M.row, f"{what}: row"), _integer_array(M.col, f"{what}: col")]
        data = np.asarray(M.data)
        if data.ndim != 1 or data.dtype.kind not in "biuf":
            raise ShapeError(f"{what}: data must be a 1-d numeric array, got {data.ndim}-d {data.dtype}")
        for c, n in zip(coords, shape):
            if c.size != data.size:
                raise ShapeError(f"{what}: {c.size} coordinates for {data.size} entries")
            if c.size and (c.min() < 0 or c.max() >= n):
                raise ShapeError(f"{what}: index {c[(c < 0) | (c >= n)][0]} is outside 0..{n - 1}")
    elif np.asarray(M.data).dtype.kind not in "biufO":
        raise ShapeError(f"{what}: entries must be numeric, got {np.asarray(M.data).dtype}")


@dataclass(frozen=True)
class SamplingArrays:
    """Flat arrays a compiled kernel needs to sample ``(s', r)`` from ``(s, a)``.

    Row ``s * n_actions + a`` spans ``indptr[row]:indptr[row + 1]`` of ``indices``
    (successor states), ``cumprob`` (running sum of probabilities, last entry exactly 1)
    and ``reward`` (reward of that transition).
    """

    n_states: int
    n_actions: int
    indptr: np.ndarray
    indices: np.ndarray
    cumprob: np.ndarray
    reward: np.ndarray
    terminal: np.ndarray
    initial_cumprob: np.ndarray


@dataclass(frozen=True)
class CSRArrays:
    """The flat arrays of a CSR matrix plus the expected rewards of its rows, for compiled kernels.

    ``indptr`` is int64, ``indices`` int32 (half the memory traffic of int64); rows are
    ``s * A + a`` for a model (``A`` actions, see :meth:`TabularMDP.bellman_arrays`) or ``s``
    for the matrix of a policy (``A = 1``).
    """

    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    reward: np.ndarray
    n_states: int
    n_actions: int


class TabularMDP:
    """A finite Markov decision process, validated on construction.

    Parameters
    ----------
    P : array_like or scipy.sparse matrix
        Transition probabilities: a dense ``(S, A, S)`` array with ``P[s, a, s']``, or a
        sparse matrix of shape ``(S * A, S)`` whose row ``s * A + a`` is P(.|s,a).
    R : array_like or scipy.sparse matrix
        Rewards as ``R(s, a, s')`` (``(S, A, S)`` dense, or sparse ``(S * A, S)`` with entries
        where P is non-zero), ``R(s, a)`` (``(S, A)``) or ``R(s)`` (``(S,)``, received on leaving s).
    gamma : float
        Discount factor in [0, 1]. ``gamma = 1`` is meant for episodic problems.
    terminal : sequence of int or bool mask, optional
        Terminal states (value 0, no outgoing reward).
    initial : array_like, optional
        Initial-state distribution; defaults to uniform over the non-terminal states.
    state_labels, action_labels : sequence of str, optional
        Names used in messages, files and pictures.
    sparse : {"auto", True, False}
        Storage: dense arrays for small models, CSR for large ones; ``"auto"`` keeps a sparse
        input sparse and stores a dense input sparse when it has more than
        ``AUTO_SPARSE_ENTRIES`` entries.
    atol : float
        Tolerance for a probability row to sum to one.
    name : str, optional
        A name for messages and summaries.
    layout : GridLayout, optional
        Where states sit on a grid (grid environments set it), for printouts and pictures.
    terminal_values : array_like or mapping, optional
        The utility convention: fixed values ``U(s)`` of the terminal states, an ``(S,)`` array
        (zero off the terminal states) or a mapping ``{state: value}``. ``None`` (default)
        keeps terminal value 0 with rewards on the incoming transitions.

    Raises
    ------
    ShapeError, ProbabilityError, StochasticError, DiscountError, RewardError, TerminalRewardError
        With a message that names the offending state, action or entry.
    """

    def __init__(
        self,
        P: Any,
        R: Any,
        gamma: float,
        *,
        terminal: Sequence[int] | np.ndarray | None = None,
        initial: Sequence[float] | np.ndarray | None = None,
        state_labels: Sequence[str] | None = None,
        action_labels: Sequence[str] | None = None,
        sparse: bool | str = "auto",
        atol: float = DEFAULT_ATOL,
        name: str | None = None,
        layout: "GridLayout | None" = None,
        terminal_values: Any = None,
    ) -> None:
        self.layout = layout
        self.gamma = validate_gamma(gamma)
        self.atol = validate_atol(atol)
        self.name = name
        csr, S, A, dense_P = _as_transition_csr(P)
        self.n_states, self.n_actions = S, A
        self.state_labels = validate_labels(state_labels, S, "state")
        self.action_labels = validate_labels(action_labels, A, "action")
        self.terminal = _terminal_mask(terminal, S)

        self._check_probabilities(csr)
        csr = self._fill_terminal_rows(csr)
        reward = _aligned_rewards(R, csr, S, A, self)
        self._check_terminal_rewards(csr, reward)

        self.P_csr: sp.csr_matrix = csr
        self.terminal_values: np.ndarray | None = self._terminal_values(terminal_values)
        self._base_reward: np.ndarray = reward
        self._fold_rewards()
        # Transitions the Bellman operators use: terminal rows and columns removed, so a
        # terminal state has value 0 and contributes nothing as a successor.
        keep_rows = np.repeat(~self.terminal, A).astype(np.float64)
        keep_cols = (~self.terminal).astype(np.float64)
        self._P_eff: sp.csr_matrix = (sp.diags(keep_rows, format="csr") @ csr @ sp.diags(keep_cols, format="csr")).tocsr()
        self._P_eff.eliminate_zeros()
        self._P_eff.sort_indices()

        if sparse == "auto":
            use_sparse = dense_P is None or S * A * S > AUTO_SPARSE_ENTRIES
        elif isinstance(sparse, bool):
            use_sparse = sparse
        else:
            raise ModelError(f"sparse must be 'auto', True or False, got {sparse!r}")
        self.is_sparse = bool(use_sparse)
        self._P_eff_dense: np.ndarray | None = None
        if not self.is_sparse:
            self._P_eff_dense = self._P_eff.toarray()
        self.initial = self._initial(initial)
        self._sampling: SamplingArrays | None = None
        self._bellman_arrays: CSRArrays | None = None

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_gymnasium(cls, P_table: dict, n_states: int, n_actions: int, gamma: float, **kwargs: Any) -> "TabularMDP":
        """Build from a Gymnasium toy-text ``P`` table ``{s: {a: [(p, s', r, done), ...]}}``.

        A transition flagged ``done`` ends the episode, so the state it enters is terminal and
        the rows Gymnasium lists for such a state (it never acts from it) are cut. When a state
        is entered both with ``done=True`` and ``done=False`` (it both ends some episodes and
        continues others), the ending transitions go to one extra absorbing state, labelled
        ``"terminal"``, appended after the ``n_states`` real ones. Entries listing the same
        next state twice are merged: probabilities add up and the reward becomes the
        probability-weighted mean (the expected reward of that transition), never the last one.
        ``terminal`` passed explicitly overrides the detection.
        """
        S, A = int(n_states), int(n_actions)
        entries = []  # (s, a, p, s2, r, done)
        done_into = np.zeros(S, dtype=bool)
        for s in range(S):
            row = P_table.get(s) if isinstance(P_table, dict) else None
            if row is None:
                raise ShapeError(f"P table has no entry for state {s} (expected states 0..{S - 1})")
            for a in range(A):
                if a not in row:
                    raise ShapeError(f"P table has no entry for state {s}, action {a}")
                for item in row[a]:
                    if len(item) != 4:
                        raise ShapeError(f"P[{s}][{a}] entries must be (p, s', r, done), got {item!r}")
                    p, s2, r, done = item
                    s2 = int(s2)
                    if not 0 <= s2 < S:
                        raise ShapeError(f"P[{s}][{a}] leads to state {s2}, outside 0..{S - 1}")
                    entries.append((s, a, float(p), s2, float(r), bool(done)))
                    if done:
                        done_into[s2] = True
        if "terminal" in kwargs:
            terminal = _terminal_mask(kwargs.pop("terminal"), S)
            mixed = np.zeros(S, dtype=bool)
        else:
            # A state entered with done=True is terminal unless the agent also acts there: it is
            # reached, by transitions that do not end the episode, from the start states (from
            # every state entered without done=True when no start distribution is given).
            # Gymnasium lists rows even for states no episode acts in (Taxi's "delivered"
            # states); those rows are cut, not taken as evidence.
            init = kwargs.get("initial")
            if init is not None:
                acting = np.asarray(init, dtype=np.float64).ravel()[:S] > 0
            else:
                acting = ~done_into
            succ: dict[int, list[int]] = {}
            for s, a, p, s2, r, done in entries:
                if not done and p > 0:
                    succ.setdefault(s, []).append(s2)
            stack = list(np.flatnonzero(acting))
            while stack:
                u = int(stack.pop())
                for v in succ.get(u, ()):
                    if not acting[v]:
                        acting[v] = True
                        stack.append(v)
            mixed = done_into & acting
            terminal = done_into & ~acting
        extra = bool(mixed.any())
        n = S + 1 if extra else S
        Pd = np.zeros((n, A, n))
        PR = np.zeros((n, A, n))  # probability-weighted reward sums
        for s, a, p, s2, r, done in entries:
            if terminal[s]:
                continue  # a terminal state never acts: Gymnasium's rows for it are cut
            target = S if (done and mixed[s2]) else s2
            Pd[s, a, target] += p
            PR[s, a, target] += p * r
        with np.errstate(divide="ignore", invalid="ignore"):
            Rd = np.where(Pd > 0, PR / np.where(Pd > 0, Pd, 1.0), 0.0)
        term = np.concatenate([terminal, [True]]) if extra else terminal
        if extra:
            for key in ("initial",):
                if kwargs.get(key) is not None:
                    kwargs[key] = np.append(np.asarray(kwargs[key], dtype=np.float64).ravel(), 0.0)
            labels = kwargs.get("state_labels")
            kwargs["state_labels"] = [*(labels if labels is not None else map(str, range(S))), "terminal"]
        return cls(Pd, Rd, gamma, terminal=np.flatnonzero(term), **kwargs)

    @classmethod
    def from_pymdptoolbox(cls, P: Any, R: Any, gamma: float, **kwargs: Any) -> "TabularMDP":
        """Build from pymdptoolbox's layout, accepting every transition and reward form it accepts.

        ``P``: an ``(A, S, S)`` array, or a list, tuple or object array of ``A`` dense or sparse
        ``(S, S)`` matrices. ``R``: an ``(S,)`` array (reward of the state), ``(S, A)`` array,
        ``(A, S, S)`` array, or a list, tuple or object array of ``A`` per-action items, each
        an ``(S, S)`` dense or sparse matrix ``R[a][s, s']``, an ``(S, 1)`` column (reward of
        ``s``) or an ``(S,)`` / ``(1, S)`` row, which pymdptoolbox broadcasts over the rows of
        ``P[a]`` so that it becomes the reward of the *successor* ``s'`` (we do the same, so
        both packages compute the same expected rewards). A list whose length is not ``A``
        is read as the ``(S,)`` vector, as pymdptoolbox reads it.
        """
        for a, Pa in enumerate(P):
            if sp.issparse(Pa):
                validate_sparse_structure(Pa, f"P[{a}]")
        mats = [sp.csr_matrix(Pa, dtype=np.float64) for Pa in P]
        if not mats:
            raise ShapeError("P has no actions (pymdptoolbox layout: A matrices of shape (S, S))")
        A, S = len(mats), mats[0].shape[0]
        for a, m in enumerate(mats):
            if m.shape != (S, S):
                raise ShapeError(f"P[{a}] has shape {m.shape}; every action's matrix must be ({S}, {S})")
            m.sum_duplicates()
            m.sort_indices()
        stacked = sp.vstack(mats).tocsr()  # rows a*S + s
        perm = np.arange(S * A).reshape(A, S).T.ravel()  # our row s*A+a <- their a*S+s
        csr = stacked[perm]
        return cls(csr, _pymdptoolbox_rewards(R, mats, S, A)[perm], gamma, **kwargs)

    def with_gamma(self, gamma: float) -> "TabularMDP":
        """The same model with another discount (arrays are shared, nothing is re-validated).

        Under the utility convention the folded rewards ``gamma U(s')`` depend on the
        discount, so they are recomputed (and the cached kernel arrays rebuilt).
        """
        other = object.__new__(TabularMDP)
        other.__dict__.update(self.__dict__)
        other.gamma = validate_gamma(gamma)
        if self.terminal_values is not None:
            other._fold_rewards()
        return other

    def values_with_terminals(self, V: np.ndarray) -> np.ndarray:
        """A copy of ``V`` with the terminal states at their fixed utilities (unchanged if none are set).

        The solvers compute with terminal states at 0 and ``gamma U`` folded into the
        incoming rewards; this is the same value function written the utility way.
        """
        out = np.array(V, dtype=np.float64, copy=True)
        if self.terminal_values is not None:
            out[self.terminal] = self.terminal_values[self.terminal]
        return out

    def first_backup(self) -> np.ndarray:
        """``T V_0`` for ``V_0 = 0`` everywhere, terminal states included.

        In the default convention this is the first sweep of value iteration. Under the
        utility convention it is ``U`` on terminal states and ``max_a`` of the rewards *before*
        folding elsewhere (reaching a terminal whose ``V_0`` is 0 is worth nothing yet):
        Russell & Norvig's ``U_1``.
        """
        S, A = self.n_states, self.n_actions
        row_of = np.repeat(np.arange(S * A), np.diff(self.P_csr.indptr))
        r = np.bincount(row_of, weights=self.P_csr.data * self._base_reward, minlength=S * A).reshape(S, A)
        v = r.max(axis=1)
        v[self.terminal] = 0.0 if self.terminal_values is None else self.terminal_values[self.terminal]
        return v

    # ------------------------------------------------------------------ views
    @property
    def S(self) -> int:
        """Number of states."""
        return self.n_states

    @property
    def A(self) -> int:
        """Number of actions."""
        return self.n_actions

    @property
    def P(self) -> np.ndarray | sp.csr_matrix:
        """Transition probabilities: dense ``(S, A, S)`` for a dense model, else the CSR matrix."""
        if self.is_sparse:
            return self.P_csr
        return self.P_csr.toarray().reshape(self.n_states, self.n_actions, self.n_states)

    def P_dense(self) -> np.ndarray:
        """Dense ``(S, A, S)`` copy of the transition probabilities (small models only)."""
        entries = self.n_states * self.n_actions * self.n_states
        if entries > 50_000_000:
            raise ModelError(f"model too large to densify ({entries:,} entries); use P_csr")
        return self.P_csr.toarray().reshape(self.n_states, self.n_actions, self.n_states)

    def R_dense(self) -> np.ndarray:
        """Dense ``(S, A, S)`` rewards R(s, a, s') (zero where P is zero; small models only)."""
        R = sp.csr_matrix((self.reward_data, self.P_csr.indices, self.P_csr.indptr), shape=self.P_csr.shape)
        return R.toarray().reshape(self.n_states, self.n_actions, self.n_states)

    @property
    def nnz(self) -> int:
        """Number of stored transitions (non-zero P(s'|s,a))."""
        return int(self.P_csr.nnz)

    def state_name(self, s: int) -> str:
        """Label of state ``s`` for messages."""
        return self.state_labels[s]

    def transitions(self):
        """Yield every stored transition as ``(s, a, s', p, r)``, the model-file row format.

        ``r`` is the reward as given, before any utility-convention folding (see
        ``terminal_values``), so a saved model reads back the same.
        """
        csr, A = self.P_csr, self.n_actions
        for row in range(csr.shape[0]):
            s, a = divmod(row, A)
            for k in range(csr.indptr[row], csr.indptr[row + 1]):
                yield s, a, int(csr.indices[k]), float(csr.data[k]), float(self._base_reward[k])

    # ------------------------------------------------------------------ Bellman operators
    def bellman_csr(self) -> sp.csr_matrix:
        """The transitions the Bellman operators use: ``(S * A, S)`` CSR, row ``s * A + a``.

        Terminal rows and columns are removed (a terminal state has value 0 and contributes
        nothing as a successor), explicit zeros eliminated, indices sorted. Shared with the
        model, not a copy: do not modify it.
        """
        return self._P_eff

    def bellman_arrays(self) -> CSRArrays:
        """:meth:`bellman_csr` as flat kernel arrays with ``reward = r(s, a)`` flattened (cached).

        What the compiled sweeps of :mod:`bellmanrl.planning` read; built once per model and
        shared by its :meth:`with_gamma` copies (the arrays do not depend on the discount).
        """
        if self._bellman_arrays is None:
            P = self._P_eff
            self._bellman_arrays = CSRArrays(
                np.ascontiguousarray(P.indptr, dtype=np.int64),
                np.ascontiguousarray(P.indices, dtype=np.int32),
                np.ascontiguousarray(P.data, dtype=np.float64),
                np.ascontiguousarray(self.r_sa.ravel(), dtype=np.float64),
                self.n_states,
                self.n_actions,
            )
        return self._bellman_arrays

    def expected_next_value(self, V: np.ndarray) -> np.ndarray:
        """``sum_s' P(s'|s,a) V(s')`` as an ``(S, A)`` array (zero for terminal states)."""
        V = np.asarray(V, dtype=np.float64)
        if self._P_eff_dense is not None:
            flat = self._P_eff_dense @ V
        else:
            flat = self._P_eff @ V
        return flat.reshape(self.n_states, self.n_actions)

    def q_from_v(self, V: np.ndarray, gamma: float | None = None) -> np.ndarray:
        """One-step lookahead ``Q(s,a) = r(s,a) + gamma sum_s' P(s'|s,a) V(s')`` (Sutton & Barto eq. 4.6)."""
        g = self.gamma if gamma is None else gamma
        return self.r_sa + g * self.expected_next_value(V)

    def bellman_optimality(self, V: np.ndarray) -> np.ndarray:
        """The optimality backup ``(T V)(s) = max_a Q(s, a)`` (Sutton & Barto eq. 4.10)."""
        return self.q_from_v(V).max(axis=1)

    def bellman_expectation(self, V: np.ndarray, policy: np.ndarray) -> np.ndarray:
        """The expectation backup ``(T_pi V)(s) = sum_a pi(a|s) Q(s, a)`` (Sutton & Barto eq. 4.5).

        ``policy`` is an ``(S, A)`` matrix of action probabilities or an ``(S,)`` array of actions.
        """
        Q = self.q_from_v(V)
        pi = np.asarray(policy)
        if pi.ndim == 1:
            return Q[np.arange(self.n_states), pi.astype(np.int64)]
        return np.einsum("sa,sa->s", pi, Q)

    def policy_model(self, policy: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
        """The Markov reward process a policy induces: ``(P_pi, r_pi)``.

        ``P_pi`` is a sparse ``(S, S)`` matrix with zero rows at terminal states, so the
        linear system ``(I - gamma P_pi) v = r_pi`` gives ``v = 0`` there.
        """
        S, A = self.n_states, self.n_actions
        pi = policy_matrix(policy, S, A)
        rows = np.repeat(np.arange(S), A)
        cols = np.arange(S * A)
        D = sp.csr_matrix((pi.ravel(), (rows, cols)), shape=(S, S * A))
        P_pi = (D @ self._P_eff).tocsr()
        r_pi = np.einsum("sa,sa->s", pi, self.r_sa)
        return P_pi, r_pi

    # ------------------------------------------------------------------ sampling
    def sampling_arrays(self) -> SamplingArrays:
        """Flat CSR arrays with cumulative probabilities, for compiled samplers (cached)."""
        if self._sampling is None:
            csr = self.P_csr
            cum = np.empty_like(csr.data)
            for row in range(csr.shape[0]):  # once per model; rows are short
                lo, hi = csr.indptr[row], csr.indptr[row + 1]
                if hi > lo:
                    c = np.cumsum(csr.data[lo:hi])
                    c[-1] = 1.0
                    cum[lo:hi] = c
            init = np.cumsum(self.initial)
            init[-1] = 1.0
            self._sampling = SamplingArrays(
                self.n_states,
                self.n_actions,
                csr.indptr.astype(np.int64),
                csr.indices.astype(np.int64),
                cum,
                self.reward_data.copy(),
                self.terminal.copy(),
                init,
            )
        return self._sampling

    def sample_initial(self, rng: np.random.Generator) -> int:
        """Draw a start state from the initial distribution."""
        return int(np.searchsorted(self.sampling_arrays().initial_cumprob, rng.random(), side="right"))

    def sample_step(self, s: int, a: int, rng: np.random.Generator) -> tuple[int, float]:
        """Draw ``(s', r)`` from P(.|s,a) with the given generator."""
        arr = self.sampling_arrays()
        row = s * self.n_actions + a
        lo, hi = arr.indptr[row], arr.indptr[row + 1]
        k = lo + int(np.searchsorted(arr.cumprob[lo:hi], rng.random(), side="right"))
        k = min(k, hi - 1)
        return int(arr.indices[k]), float(arr.reward[k])

    # ------------------------------------------------------------------ validation internals
    def _where(self, s: int, a: int | None = None, s2: int | None = None) -> str:
        parts = [f"s={s} ({self.state_labels[s]!s})"]
        if a is not None:
            parts.append(f"a={a} ({self.action_labels[a]!s})")
        if s2 is not None:
            parts.append(f"s'={s2} ({self.state_labels[s2]!s})")
        return ", ".join(parts)

    def _check_probabilities(self, csr: sp.csr_matrix) -> None:
        data = csr.data
        bad = ~np.isfinite(data) | (data < 0)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            row = int(np.searchsorted(csr.indptr, k, side="right") - 1)
            s, a = divmod(row, self.n_actions)
            kind = "NaN" if np.isnan(data[k]) else ("infinite" if not np.isfinite(data[k]) else "negative")
            raise ProbabilityError(
                f"transition probability P({self._where(s, a, int(csr.indices[k]))}) = {data[k]} is {kind}"
            )
        sums = np.asarray(csr.sum(axis=1)).ravel()
        term_rows = np.repeat(self.terminal, self.n_actions)
        ok = np.abs(sums - 1.0) <= self.atol
        ok |= term_rows & (sums == 0.0)
        if not ok.all():
            row = int(np.flatnonzero(~ok)[0])
            s, a = divmod(row, self.n_actions)
            raise StochasticError(
                f"transition probabilities of ({self._where(s, a)}) sum to {sums[row]:.12g}, "
                f"not 1 (tolerance {self.atol:g})"
            )

    def _terminal_values(self, values: Any) -> np.ndarray | None:
        if values is None:
            return None
        S = self.n_states
        out = np.zeros(S)
        if isinstance(values, dict):
            for k, v in values.items():
                i = self.state_labels.index(k) if isinstance(k, str) and k in self.state_labels else int(k)
                if not 0 <= i < S:
                    raise ShapeError(f"terminal value given for state {k!r}, outside 0..{S - 1}")
                out[i] = float(v)
        else:
            arr = np.asarray(values, dtype=np.float64).ravel()
            if arr.shape != (S,):
                raise ShapeError(f"terminal_values has {arr.size} entries, expected {S} (one per state)")
            out[:] = arr
        if not np.all(np.isfinite(out)):
            s = int(np.flatnonzero(~np.isfinite(out))[0])
            raise RewardError(f"terminal value of {self._where(s)} is {out[s]}, not finite")
        stray = (out != 0.0) & ~self.terminal
        if stray.any():
            s = int(np.flatnonzero(stray)[0])
            raise TerminalRewardError(f"terminal value {out[s]} given for {self._where(s)}, which is not terminal")
        return out

    def _fold_rewards(self) -> None:
        """Set ``reward_data`` and ``r_sa``: the rewards, plus ``gamma U(s')`` on transitions into terminals."""
        S, A, csr = self.n_states, self.n_actions, self.P_csr
        row_of = np.repeat(np.arange(S * A), np.diff(csr.indptr))
        reward = self._base_reward
        if self.terminal_values is not None:
            from_open = ~self.terminal[row_of // A]
            reward = reward + np.where(from_open, self.gamma * self.terminal_values[csr.indices], 0.0)
        self.reward_data = reward
        # Expected reward r(s, a) = sum_s' P(s'|s,a) R(s,a,s').
        self.r_sa = np.bincount(row_of, weights=csr.data * reward, minlength=S * A).reshape(S, A)
        self.r_sa[self.terminal] = 0.0
        self._sampling = None
        self._bellman_arrays = None

    def _fill_terminal_rows(self, csr: sp.csr_matrix) -> sp.csr_matrix:
        """Give empty terminal rows a self-loop so sampling from them is defined."""
        empty = np.flatnonzero(np.diff(csr.indptr) == 0)
        if empty.size == 0:
            return csr
        s = empty // self.n_actions
        loops = sp.csr_matrix((np.ones(empty.size), (empty, s)), shape=csr.shape)
        out = (csr + loops).tocsr()
        out.sort_indices()
        return out

    def _check_terminal_rewards(self, csr: sp.csr_matrix, reward: np.ndarray) -> None:
        if not self.terminal.any():
            return
        rows = np.repeat(np.arange(csr.shape[0]), np.diff(csr.indptr))
        s_of = rows // self.n_actions
        bad = self.terminal[s_of] & (reward != 0.0) & (csr.data > 0)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            s, a = divmod(int(rows[k]), self.n_actions)
            raise TerminalRewardError(
                f"terminal state {self._where(s)} has outgoing reward {reward[k]} "
                f"(action {a}, to s'={int(csr.indices[k])}); terminal states must have no outgoing reward"
            )

    def _initial(self, initial: Any) -> np.ndarray:
        S = self.n_states
        if initial is None:
            mask = ~self.terminal if (~self.terminal).any() else np.ones(S, dtype=bool)
            return mask / mask.sum()
        return validate_distribution(initial, S, size_note=f"expected {S} (one per state)", state_name=self._where,
                                     atol=max(self.atol, 1e-8))

    def __repr__(self) -> str:
        kind = "sparse" if self.is_sparse else "dense"
        nm = f" {self.name!r}" if self.name else ""
        return (
            f"TabularMDP{nm}(S={self.n_states}, A={self.n_actions}, gamma={self.gamma}, "
            f"terminal={int(self.terminal.sum())}, nnz={self.nnz}, {kind})"
        )


# ---------------------------------------------------------------------- module helpers
def policy_matrix(policy: Any, n_states: int, n_actions: int) -> np.ndarray:
    """Return a policy as an ``(S, A)`` matrix of probabilities.

    Accepts an ``(S,)`` array of action indices (deterministic) or an ``(S, A)`` matrix
    whose rows are distributions, and validates either.
    """
    from bellmanrl.errors import PolicyError

    pi = np.asarray(policy)
    if pi.ndim == 1:
        if pi.shape[0] != n_states:
            raise PolicyError(f"policy has {pi.shape[0]} entries, expected one action per state ({n_states})")
        if not np.issubdtype(pi.dtype, np.integer):
            if not np.all(np.equal(np.mod(pi, 1), 0)):
                raise PolicyError("a deterministic policy must hold integer action indices")
            pi = pi.astype(np.int64)
        if (pi < 0).any() or (pi >= n_actions).any():
            s = int(np.flatnonzero((pi < 0) | (pi >= n_actions))[0])
            raise PolicyError(f"policy picks action {pi[s]} in state {s}; actions are 0..{n_actions - 1}")
        out = np.zeros((n_states, n_actions))
        out[np.arange(n_states), pi] = 1.0
        return out
    if pi.shape != (n_states, n_actions):
        raise PolicyError(f"stochastic policy has shape {pi.shape}, expected ({n_states}, {n_actions})")
    pi = pi.astype(np.float64)
    if not np.all(np.isfinite(pi)) or (pi < 0).any():
        s = int(np.flatnonzero((~np.isfinite(pi) | (pi < 0)).any(axis=1))[0])
        raise PolicyError(f"policy row of state {s} has a negative or non-finite probability")
    sums = pi.sum(axis=1)
    if np.any(np.abs(sums - 1.0) > 1e-8):
        s = int(np.flatnonzero(np.abs(sums - 1.0) > 1e-8)[0])
        raise PolicyError(f"policy row of state {s} sums to {sums[s]:.12g}, not 1")
    return pi


def validate_labels(labels: Sequence[str] | None, n: int, what: str) -> tuple[str, ...]:
    """Names of ``n`` states or actions (``what``) as strings; ``"0".."n-1"`` when none are given.

    Raises :class:`ShapeError` for the wrong count or a repeated name.
    """
    if labels is None:
        return tuple(str(i) for i in range(n))
    labels = tuple(str(x) for x in labels)
    if len(labels) != n:
        raise ShapeError(f"{len(labels)} {what} labels given for {n} {what}s")
    if len(set(labels)) != n:
        raise ShapeError(f"{what} labels must be unique")
    return labels


def _terminal_mask(terminal: Any, S: int) -> np.ndarray:
    mask = np.zeros(S, dtype=bool)
    if terminal is None:
        return mask
    try:
        t = np.asarray(terminal)
    except (TypeError, ValueError, OverflowError):
        raise ShapeError(f"terminal states must be integer indices or a boolean mask, got {terminal!r}"[:300]) from None
    if t.dtype == bool:
        if t.shape != (S,):
            raise ShapeError(f"terminal mask has shape {t.shape}, expected ({S},)")
        return t.copy()
    if t.dtype.kind == "f" and t.size and not np.all(np.isfinite(t) & (t == np.round(t))):
        raise ShapeError(f"terminal states must be integer indices or a boolean mask, got {terminal!r}")
    if t.size and t.dtype.kind not in "iuf":
        raise ShapeError(f"terminal states must be integer indices or a boolean mask, got {t.dtype} entries")
    if t.size and t.dtype.kind == "f" and np.abs(t).max() > 2**62:
        raise ShapeError(f"terminal state {t[np.abs(t) > 2**62][0]:g} is out of range 0..{S - 1}")
    t = t.astype(np.int64).ravel()
    if t.size and ((t < 0).any() or (t >= S).any()):
        bad = int(t[(t < 0) | (t >= S)][0])
        raise ShapeError(f"terminal state {bad} is out of range 0..{S - 1}")
    mask[t] = True
    return mask


def _as_transition_csr(P: Any) -> tuple[sp.csr_matrix, int, int, np.ndarray | None]:
    """Normalize P to CSR ``(S*A, S)``; return it with S, A and the dense input if any."""
    if sp.issparse(P):
        validate_sparse_structure(P, "sparse P")
        csr = sp.csr_matrix(P, dtype=np.float64)
        n_rows, S = csr.shape
        if S == 0 or n_rows % S != 0:
            raise ShapeError(
                f"sparse P must have shape (S*A, S) with row s*A+a; got {csr.shape}, "
                f"whose row count is not a multiple of the {S} columns"
            )
        csr.sum_duplicates()
        csr.sort_indices()
        return csr, S, n_rows // S, None
    try:
        arr = np.asarray(P, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"P must be a numeric (S, A, S) array: {exc}") from None
    if arr.ndim != 3:
        raise ShapeError(f"dense P must have 3 dimensions (S, A, S), got shape {arr.shape}")
    S, A, S2 = arr.shape
    if S != S2 or S == 0 or A == 0:
        raise ShapeError(f"dense P must have shape (S, A, S), got {arr.shape}")
    # CSR keeps every non-zero entry, NaN and negatives included, for validation to report.
    csr = sp.csr_matrix(arr.reshape(S * A, S))
    csr.sort_indices()
    return csr, S, A, arr


def _pymdptoolbox_rewards(R: Any, mats: list[sp.csr_matrix], S: int, A: int) -> sp.csr_matrix:
    """pymdptoolbox's reward forms as a sparse ``(A * S, S)`` matrix on the pattern of ``P`` (rows ``a*S + s``).

    Follows pymdptoolbox's ``MDP._computeReward`` dispatch: a non-object array by its number
    of dimensions (1: ``R(s)``, 2: ``R(s, a)``, 3: ``R[a, s, s']``); otherwise a sequence of
    ``A`` per-action items, or, when its length is not ``A``, one ``(S,)`` vector.
    """
    if sp.issparse(R):
        R = R.toarray()
    arr = None
    if isinstance(R, np.ndarray) and R.dtype != object:
        arr = R
    elif not (isinstance(R, (list, tuple)) or (isinstance(R, np.ndarray) and R.dtype == object)):
        arr = np.asarray(R)
    if arr is not None and arr.ndim in (1, 2):
        try:
            arr = np.asarray(arr, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ShapeError(f"R must be numeric: {exc}") from None
        if arr.shape == (S,):
            items = [arr.reshape(S, 1)] * A  # R(s): a column, whatever the action
        elif arr.shape == (S, A):
            items = [arr[:, a].reshape(S, 1) for a in range(A)]
        else:
            raise ShapeError(f"a {arr.ndim}-d R must have shape ({S},) or (S, A) = ({S}, {A}); got {arr.shape}")
    elif arr is not None:
        if arr.ndim != 3 or arr.shape[0] != A:
            raise ShapeError(f"a 3-d R must have shape (A, S, S) = ({A}, {S}, {S}); got {arr.shape}")
        items = list(arr)
    elif len(R) == A:
        items = list(R)
    else:
        items = [np.asarray(R, dtype=np.float64).reshape(S, 1)] * A
    blocks = []
    for a, (item, Pa) in enumerate(zip(items, mats)):
        rows = np.repeat(np.arange(S), np.diff(Pa.indptr))
        cols = Pa.indices
        if sp.issparse(item) and item.shape == (S, S):
            values = np.asarray(sp.csr_matrix(item, dtype=np.float64)[rows, cols]).ravel()
        else:
            x = item.toarray() if sp.issparse(item) else item
            try:
                x = np.asarray(x, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ShapeError(f"R[{a}] must be numeric: {exc}") from None
            if x.shape == (S, S):
                values = x[rows, cols]
            elif x.shape == (S, 1):
                values = x[rows, 0]  # reward of the state s
            elif x.shape in ((S,), (1, S)):
                values = x.reshape(S)[cols]  # broadcast over rows: reward of the successor s'
            else:
                raise ShapeError(f"R[{a}] has shape {x.shape}; pymdptoolbox's per-action rewards are "
                                 f"({S}, {S}), ({S},), ({S}, 1) or (1, {S})")
        blocks.append(sp.csr_matrix((values, Pa.indices.copy(), Pa.indptr.copy()), shape=(S, S)))
    return sp.vstack(blocks).tocsr()


def _aligned_rewards(R: Any, csr: sp.csr_matrix, S: int, A: int, mdp: TabularMDP) -> np.ndarray:
    """Rewards of the stored transitions, aligned with ``csr.data``."""
    rows = np.repeat(np.arange(S * A), np.diff(csr.indptr))
    cols = csr.indices
    if sp.issparse(R):
        validate_sparse_structure(R, "sparse R")
        Rc = sp.csr_matrix(R, dtype=np.float64)
        if Rc.shape != (S * A, S):
            raise ShapeError(f"sparse R must have shape (S*A, S) = ({S * A}, {S}), got {Rc.shape}")
        out = np.asarray(Rc[rows, cols]).ravel() if rows.size else np.zeros(0)
    else:
        try:
            Rd = np.asarray(R, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ShapeError(f"R must be numeric: {exc}") from None
        if Rd.shape == (S, A, S):
            out = Rd.reshape(S * A, S)[rows, cols]
            bad_full = ~np.isfinite(Rd)
            if bad_full.any():
                s, a, s2 = (int(x[0]) for x in np.nonzero(bad_full))
                raise RewardError(f"reward R({mdp._where(s, a, s2)}) = {Rd[s, a, s2]} is not finite")
        elif Rd.shape == (S, A):
            out = Rd.ravel()[rows]
        elif Rd.shape == (S,):
            out = Rd[rows // A]
        else:
            raise ShapeError(
                f"R must have shape (S, A, S) = ({S}, {A}, {S}), (S, A) = ({S}, {A}) or (S,) = ({S},); "
                f"got {Rd.shape}"
            )
    out = np.asarray(out, dtype=np.float64).copy()
    if not np.all(np.isfinite(out)):
        k = int(np.flatnonzero(~np.isfinite(out))[0])
        s, a = divmod(int(rows[k]), A)
        raise RewardError(f"reward R({mdp._where(s, a, int(cols[k]))}) = {out[k]} is not finite")
    return out
