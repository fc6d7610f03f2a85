"""Exploration strategies: epsilon-greedy, Boltzmann (softmax) and UCB count bonus.

Each strategy is an object a user can print and plot (its parameter schedule), and its
action choice is a pure function of the action values and one or two uniform random
numbers drawn by the caller. Because the functions only index and loop, the compiled
kernels compile these same functions with Numba, so both execution paths choose actions
by one rule.

Ties during learning
--------------------
A greedy choice among *exactly* equal values is broken uniformly at random (with the
second uniform number), so an agent whose table still holds its initial values does not
march into the lowest-index action forever. The *reported* greedy policy of a finished
run uses the package's deterministic lowest-index rule (:func:`bellmanrl.mdp.greedy`).

Optimistic initial values are not a strategy of their own: set ``q_init`` in the config
(e.g. ``q_init=1.0`` with ``epsilon=0``) and any strategy explores through them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba.extending import register_jitable

from bellmanrl.errors import ConfigError
from bellmanrl.tabular.schedules import Constant, Schedule
from bellmanrl.tabular.updates import row_max

EXPLORATIONS = ("epsilon-greedy", "boltzmann", "ucb")
KIND_EPSILON_GREEDY, KIND_BOLTZMANN, KIND_UCB = range(3)


# ---------------------------------------------------------------------- pure choice rules
@register_jitable
def greedy_action(q_row, u: float) -> int:
    """An action of maximal value; exact ties broken by the uniform number ``u`` in [0, 1)."""
    best = q_row[0]
    n_best = 1
    for a in range(1, len(q_row)):
        if q_row[a] > best:
            best = q_row[a]
            n_best = 1
        elif q_row[a] == best:
            n_best += 1
    if n_best == 1:
        for a in range(len(q_row)):
            if q_row[a] == best:
                return a
    k = min(int(u * n_best), n_best - 1)
    for a in range(len(q_row)):
        if q_row[a] == best:
            if k == 0:
                return a
            k -= 1
    return 0  # not reached


@register_jitable
def epsilon_greedy_action(q_row, epsilon: float, u1: float, u2: float) -> int:
    """With probability ``epsilon`` (``u1 < epsilon``) a uniform action ``floor(u2 * A)``, else greedy."""
    n = len(q_row)
    if u1 < epsilon:
        return min(int(u2 * n), n - 1)
    return greedy_action(q_row, u2)


@register_jitable
def epsilon_greedy_probs(q_row, epsilon: float, out) -> None:
    """Fill ``out`` with the epsilon-greedy probabilities (greedy mass split over exact ties)."""
    n = len(q_row)
    best = row_max(q_row)
    n_best = 0
    for a in range(n):
        if q_row[a] == best:
            n_best += 1
    for a in range(n):
        out[a] = epsilon / n + ((1.0 - epsilon) / n_best if q_row[a] == best else 0.0)


@register_jitable
def boltzmann_probs(q_row, temperature: float, out) -> None:
    """Fill ``out`` with softmax probabilities ``exp(Q/T) / sum exp(Q/T)`` (shifted by the max)."""
    best = row_max(q_row)
    total = 0.0
    for a in range(len(q_row)):
        out[a] = math.exp((q_row[a] - best) / temperature)
        total += out[a]
    for a in range(len(q_row)):
        out[a] /= total


@register_jitable
def boltzmann_action(q_row, temperature: float, u: float, scratch) -> int:
    """Sample from the softmax of ``q_row / temperature`` by inverting the CDF at ``u``."""
    boltzmann_probs(q_row, temperature, scratch)
    acc = 0.0
    n = len(q_row)
    for a in range(n - 1):
        acc += scratch[a]
        if u < acc:
            return a
    return n - 1


@register_jitable
def ucb_action(q_row, counts_row, c: float) -> int:
    """UCB1-style: ``argmax_a Q(s,a) + c sqrt(ln N(s) / N(s,a))``; untried actions first (lowest index).

    ``N(s) = sum_a N(s, a)`` counts the times an action was taken in ``s`` (Sutton & Barto eq. 2.10).
    Deterministic: ties go to the lowest index.
    """
    n_s = 0.0
    for a in range(len(q_row)):
        if counts_row[a] == 0:
            return a
        n_s += counts_row[a]
    log_n = math.log(n_s)
    best_a = 0
    best = -math.inf
    for a in range(len(q_row)):
        score = q_row[a] + c * math.sqrt(log_n / counts_row[a])
        if score > best:
            best = score
            best_a = a
    return best_a


@register_jitable
def greedy_probs(q_row, out) -> None:
    """One-hot probabilities of the greedy action (mass split over exact ties)."""
    epsilon_greedy_probs(q_row, 0.0, out)


# ---------------------------------------------------------------------- strategy objects
@dataclass(frozen=True)
class Exploration:
    """Base of the strategies: a name, a kind code for the kernels, and a parameter schedule."""

    schedule: Schedule = field(default_factory=lambda: Constant(value=0.1))

    kind: int = -1
    name: str = ""

    def parameter(self, episode: int, step: int) -> float:
        """The schedule's value at this episode / global step (whichever its unit counts)."""
        t = step if self.schedule.unit == "step" else episode
        return self.schedule(t)

    def plot(self, length: int = 1000, ax=None):
        """Plot the parameter schedule."""
        ax = self.schedule.plot(length, ax=ax, label=str(self))
        return ax

    #: The pure rule ``fill(q_row, parameter, out)`` writing the action probabilities into ``out``
    #: (a strategy whose choice also reads the visit counts, UCB, overrides :meth:`probabilities`).
    _fill_probs = None

    def probabilities(self, q_row, episode: int = 0, step: int = 0, counts_row=None) -> np.ndarray:
        """The action distribution this strategy would use in a state with values ``q_row``."""
        out = np.empty(len(q_row))
        self._fill_probs(np.asarray(q_row, dtype=float), self.parameter(episode, step), out)
        return out


@dataclass(frozen=True)
class EpsilonGreedy(Exploration):
    """A uniform action with probability epsilon, else greedy; epsilon follows ``schedule``."""

    kind: int = KIND_EPSILON_GREEDY
    name: str = "epsilon-greedy"
    _fill_probs = staticmethod(epsilon_greedy_probs)

    def __str__(self) -> str:
        return f"epsilon-greedy, epsilon: {self.schedule}"


@dataclass(frozen=True)
class Boltzmann(Exploration):
    """Softmax over ``Q / T``; the temperature ``T`` follows ``schedule`` (must stay positive)."""

    kind: int = KIND_BOLTZMANN
    name: str = "boltzmann"
    _fill_probs = staticmethod(boltzmann_probs)

    def __str__(self) -> str:
        return f"boltzmann, temperature: {self.schedule}"


@dataclass(frozen=True)
class UCB(Exploration):
    """Greedy on ``Q + c sqrt(ln N(s) / N(s,a))``; the schedule gives ``c``."""

    kind: int = KIND_UCB
    name: str = "ucb"

    def probabilities(self, q_row, episode: int = 0, step: int = 0, counts_row=None) -> np.ndarray:
        counts = np.zeros(len(q_row)) if counts_row is None else np.asarray(counts_row, dtype=float)
        out = np.zeros(len(q_row))
        out[ucb_action(np.asarray(q_row, dtype=float), counts, self.parameter(episode, step))] = 1.0
        return out

    def __str__(self) -> str:
        return f"ucb, c: {self.schedule}"


def make_exploration(name: str, schedule: Schedule) -> Exploration:
    """The strategy called ``name`` (one of :data:`EXPLORATIONS`) with its parameter schedule."""
    if name == "epsilon-greedy":
        return EpsilonGreedy(schedule=schedule)
    if name == "boltzmann":
        return Boltzmann(schedule=schedule)
    if name == "ucb":
        return UCB(schedule=schedule)
    raise ConfigError(f"unknown exploration {name!r}; choose one of {', '.join(EXPLORATIONS)}")
