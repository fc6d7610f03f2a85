"""Policies over a finite model: deterministic, stochastic, greedy, epsilon-greedy, typed.

A deterministic policy is an ``(S,)`` integer array of actions; a stochastic one an
``(S, A)`` matrix whose rows are distributions. Every solver and learner accepts both
(:func:`bellmanrl.mdp.model.policy_matrix` converts).

Tie rule of :func:`greedy`: among actions whose value is within ``tol`` of the row
maximum, the lowest action index wins. It is deterministic, so policy iteration cannot
cycle between equally good actions, and it matches ``numpy.argmax`` on exact ties.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bellmanrl.errors import PolicyError
from bellmanrl.mdp.model import TabularMDP, policy_matrix

__all__ = ["ARROWS", "epsilon_greedy", "format_policy", "greedy", "parse_policy", "policy_matrix", "uniform_random"]

#: Letters and arrows accepted for grid moves, keyed by canonical direction name.
ARROWS = {
    "left": ("L", "←", "<", "W"),
    "down": ("D", "↓", "v", "S"),
    "right": ("R", "→", ">", "E"),
    "up": ("U", "↑", "^", "N"),
}
_GLYPH = {"left": "←", "down": "↓", "right": "→", "up": "↑"}


def uniform_random(n_states: int, n_actions: int) -> np.ndarray:
    """The equiprobable policy, pi(a|s) = 1/A."""
    return np.full((n_states, n_actions), 1.0 / n_actions)


def greedy(Q: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Greedy actions ``argmax_a Q(s, a)``; ties within ``tol`` go to the lowest index."""
    Q = np.asarray(Q, dtype=np.float64)
    best = Q.max(axis=1, keepdims=True)
    return np.argmax(Q >= best - tol, axis=1).astype(np.int64)


def epsilon_greedy(Q: np.ndarray, epsilon: float, tol: float = 1e-12) -> np.ndarray:
    """The epsilon-greedy policy matrix: 1 - eps + eps/A on the greedy action, eps/A elsewhere."""
    if not (0.0 <= epsilon <= 1.0):
        raise PolicyError(f"epsilon must lie in [0, 1], got {epsilon}")
    Q = np.asarray(Q, dtype=np.float64)
    S, A = Q.shape
    pi = np.full((S, A), epsilon / A)
    pi[np.arange(S), greedy(Q, tol)] += 1.0 - epsilon
    return pi


def _direction(label: str) -> str | None:
    low = label.lower()
    for name in ARROWS:
        if low == name or low.startswith(name):
            return name
    return None


def parse_policy(text: str, mdp: TabularMDP | None = None, action_labels: Sequence[str] | None = None) -> np.ndarray:
    """Read a policy typed as letters or arrows, one character per state in state order.

    Characters ``L D R U`` (also ``← ↓ → ↑``, ``< v > ^``, ``W S E N``, any case) name the grid
    moves; they are mapped to the model's action indices through its action labels
    (``"left"``, ``"down"``, ...). Whitespace, ``|`` and ``,`` are ignored, so a policy can be
    typed row by row. Terminal or solid cells may be written as ``.`` or ``#`` or any move;
    they get action 0. Digits name action indices directly.

    Examples
    --------
    >>> parse_policy("LDRU", action_labels=["left", "down", "right", "up"]).tolist()
    [0, 1, 2, 3]
    """
    labels = tuple(action_labels if action_labels is not None else (mdp.action_labels if mdp else ARROWS))
    lookup: dict[str, int] = {}
    for idx, lab in enumerate(labels):
        d = _direction(str(lab))
        if d is not None:
            for ch in ARROWS[d]:
                lookup[ch] = idx
                lookup[ch.lower()] = idx
        lookup.setdefault(str(lab), idx)
    chars = [c for c in text if not c.isspace() and c not in "|,"]
    out = []
    for pos, c in enumerate(chars):
        if c in ".#":
            out.append(0)
        elif c in lookup:
            out.append(lookup[c])
        elif c.isdigit() and int(c) < len(labels):
            out.append(int(c))
        else:
            raise PolicyError(
                f"policy character {c!r} at position {pos} is not a move; use L/D/R/U, arrows, or action digits"
            )
    arr = np.asarray(out, dtype=np.int64)
    if mdp is not None and arr.size != mdp.n_states:
        raise PolicyError(f"policy string has {arr.size} moves, the model has {mdp.n_states} states")
    return arr


def format_policy(policy: np.ndarray, action_labels: Sequence[str]) -> str:
    """Arrows (or action labels' first letters) for a deterministic policy, one per state."""
    out = []
    for a in np.asarray(policy, dtype=np.int64):
        d = _direction(str(action_labels[a]))
        out.append(_GLYPH[d] if d else str(action_labels[a])[:1])
    return "".join(out)
