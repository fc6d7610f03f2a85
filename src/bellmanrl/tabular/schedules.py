"""Schedules for exploration parameters and learning rates, as objects a user can print and plot.

A schedule maps a time index ``t`` (episodes or steps, its ``unit``) and, for count-based
learning rates, a visit count ``n = N(s, a)`` to a value. Every schedule also encodes
itself as five numbers (:meth:`Schedule.params`), which the compiled kernels of
:mod:`bellmanrl.tabular.kernels` evaluate with the same formulas
(:func:`schedule_value` is written so Numba can compile it unchanged).

Kinds (the first of the five numbers):

- 0 ``Constant``: ``start``;
- 1 ``LinearDecay``: ``start + (end - start) * min(t / span, 1)``;
- 2 ``ExponentialDecay``: ``max(floor, start * factor ** t)``;
- 3 ``InverseCount``: ``1 / n``, the sample average;
- 4 ``PolynomialCount``: ``start / n ** power`` (Robbins-Monro for 0.5 < power <= 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba.extending import register_jitable

from bellmanrl.validation import Validated

UNITS = ("episode", "step")

KIND_CONSTANT, KIND_LINEAR, KIND_EXPONENTIAL, KIND_INVERSE_COUNT, KIND_POLYNOMIAL = range(5)


@register_jitable
def schedule_value(params: np.ndarray, t: float, n: float) -> float:
    """Value of an encoded schedule at time ``t`` and visit count ``n`` (pure; Numba-compilable).

    ``params = [kind, start, p1, p2, unit]`` as produced by :meth:`Schedule.params`.
    """
    kind = int(params[0])
    start = params[1]
    if kind == KIND_CONSTANT:
        return start
    if kind == KIND_LINEAR:
        span = params[3]
        frac = 1.0 if span <= 0.0 else min(t / span, 1.0)
        return start + (params[2] - start) * frac
    if kind == KIND_EXPONENTIAL:
        return max(params[2], start * params[3] ** t)
    if kind == KIND_INVERSE_COUNT:
        return 1.0 / max(n, 1.0)
    return start / max(n, 1.0) ** params[2]


@dataclass(frozen=True)
class Schedule(Validated):
    """Base of every schedule: call it with ``t`` (and ``n`` for count-based rates)."""

    unit: str = "episode"

    def __post_init__(self) -> None:
        self.need(self.unit in UNITS, f"schedule unit must be one of {UNITS}, got {self.unit!r}")

    def params(self) -> np.ndarray:  # pragma: no cover - every subclass overrides
        raise NotImplementedError

    def _encode(self, kind: int, start: float, p1: float = 0.0, p2: float = 0.0) -> np.ndarray:
        """The five numbers ``[kind, start, p1, p2, unit]`` that :func:`schedule_value` reads."""
        return np.array([kind, start, p1, p2, UNITS.index(self.unit)], dtype=np.float64)

    def __call__(self, t: float = 0.0, n: float = 1.0) -> float:
        return float(schedule_value(self.params(), float(t), float(n)))

    def values(self, length: int) -> np.ndarray:
        """The first ``length`` values (over ``t`` for time schedules, over ``n = 1..length`` for counts)."""
        if self.count_based:
            return np.array([self(0, n) for n in range(1, length + 1)])
        return np.array([self(t, 1) for t in range(length)])

    @property
    def count_based(self) -> bool:
        """Whether the value depends on the visit count N(s, a) rather than on time."""
        return False

    def plot(self, length: int = 1000, ax=None, label: str | None = None):
        """Draw the schedule over its first ``length`` units (into ``ax``, else a new figure); returns the axes."""
        if ax is None:
            from bellmanrl.viz.figure import new_figure

            ax = new_figure(5, 3).add_subplot()
        x = np.arange(1, length + 1) if self.count_based else np.arange(length)
        ax.plot(x, self.values(length), label=label or str(self))
        ax.set_xlabel("visit count N(s, a)" if self.count_based else self.unit)
        ax.set_ylabel("value")
        ax.legend(fontsize=8)
        return ax


@dataclass(frozen=True)
class Constant(Schedule):
    """A fixed value."""

    value: float = 0.1

    def params(self) -> np.ndarray:
        return self._encode(KIND_CONSTANT, self.value)

    def __str__(self) -> str:
        return f"constant {self.value:g}"


@dataclass(frozen=True)
class LinearDecay(Schedule):
    """From ``start`` to ``end`` in a straight line over ``span`` units, then ``end``."""

    start: float = 1.0
    end: float = 0.0
    span: float = 1000.0

    def __post_init__(self) -> None:
        super().__post_init__()
        self.need(self.span > 0, f"linear decay span must be positive, got {self.span}")

    def params(self) -> np.ndarray:
        return self._encode(KIND_LINEAR, self.start, self.end, self.span)

    def __str__(self) -> str:
        return f"linear {self.start:g} -> {self.end:g} over {self.span:g} {self.unit}s"


@dataclass(frozen=True)
class ExponentialDecay(Schedule):
    """``max(floor, start * factor ** t)``."""

    start: float = 1.0
    factor: float = 0.99
    floor: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        self.need(0.0 < self.factor <= 1.0, f"exponential decay factor must lie in (0, 1], got {self.factor}")

    def params(self) -> np.ndarray:
        return self._encode(KIND_EXPONENTIAL, self.start, self.floor, self.factor)

    def __str__(self) -> str:
        return f"{self.start:g} * {self.factor:g}^{self.unit}, floor {self.floor:g}"


@dataclass(frozen=True)
class InverseCount(Schedule):
    """Learning rate ``1 / N(s, a)``: the running sample average (Sutton & Barto eq. 2.3)."""

    def params(self) -> np.ndarray:
        return self._encode(KIND_INVERSE_COUNT, 1.0)

    @property
    def count_based(self) -> bool:
        return True

    def __str__(self) -> str:
        return "1/N(s,a)"


@dataclass(frozen=True)
class PolynomialCount(Schedule):
    """Learning rate ``start / N(s, a) ** power``; converges for ``0.5 < power <= 1`` (Robbins-Monro)."""

    start: float = 1.0
    power: float = 0.8

    def params(self) -> np.ndarray:
        return self._encode(KIND_POLYNOMIAL, self.start, self.power)

    @property
    def count_based(self) -> bool:
        return True

    def __str__(self) -> str:
        return f"{self.start:g}/N(s,a)^{self.power:g}"


def from_params(params: np.ndarray) -> Schedule:
    """Rebuild a schedule object from its five-number encoding."""
    kind, start, p1, p2, unit = (float(x) for x in params)
    u = UNITS[int(unit)]
    k = int(kind)
    if k == KIND_CONSTANT:
        return Constant(unit=u, value=start)
    if k == KIND_LINEAR:
        return LinearDecay(unit=u, start=start, end=p1, span=p2)
    if k == KIND_EXPONENTIAL:
        return ExponentialDecay(unit=u, start=start, factor=p2, floor=p1)
    if k == KIND_INVERSE_COUNT:
        return InverseCount(unit=u)
    return PolynomialCount(unit=u, start=start, power=p1)
