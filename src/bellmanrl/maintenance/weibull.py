"""The Weibull failure law discretized to whole time steps.

A component renewed at time 0 fails at the continuous time ``X ~ Weibull(shape k, scale lam)``
with survival ``S(x) = exp(-(x / lam) ** k)``. In a simulation that advances in whole steps the
component is seen failed at the end of step ``f = ceil(X)``, so the failure step ``f`` takes the
values 1, 2, ... with

    P(f = n) = S(n - 1) - S(n),      P(f > n) = S(n),
    h(n) = P(f = n + 1 | f > n) = 1 - S(n + 1) / S(n)

(the *hazard*: the probability that a component that has worked ``n`` steps fails in the
next one). These small pure functions are what the simulator samples from and what the exact
model (:mod:`bellmanrl.maintenance.model`) reads; the tests check them against
``scipy.stats.weibull_min``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "age_cap",
    "expected_one_minus_eta",
    "hazard",
    "log_survival",
    "one_minus_eta",
    "pmf",
    "sample_failure_step",
    "survival",
]


def log_survival(n: np.ndarray | float, shape: float, scale: float) -> np.ndarray:
    """``log P(f > n) = -(n / scale) ** shape`` (exact in log space, no underflow)."""
    n = np.maximum(np.asarray(n, dtype=np.float64), 0.0)
    return -((n / scale) ** shape)


def survival(n: np.ndarray | float, shape: float, scale: float) -> np.ndarray:
    """``P(f > n)``: the probability a renewed component still works after ``n`` steps."""
    return np.exp(log_survival(n, shape, scale))


def pmf(n: np.ndarray | int, shape: float, scale: float) -> np.ndarray:
    """``P(f = n) = S(n - 1) - S(n)`` for whole steps ``n >= 1`` (zero for ``n < 1``)."""
    n = np.asarray(n, dtype=np.float64)
    out = survival(n - 1, shape, scale) - survival(n, shape, scale)
    return np.where(n >= 1, out, 0.0)


def hazard(n: np.ndarray | int, shape: float, scale: float) -> np.ndarray:
    """``h(n) = P(f = n + 1 | f > n) = 1 - S(n + 1) / S(n)``, computed as ``-expm1`` of a log ratio.

    Staying in log space keeps the hazard accurate at ages whose survival underflows.
    """
    n = np.asarray(n, dtype=np.float64)
    return -np.expm1(log_survival(n + 1, shape, scale) - log_survival(n, shape, scale))


def age_cap(shape: float, scale: float, eps: float) -> int:
    """The smallest whole age ``n`` with ``P(f > n) <= eps``: ``ceil(scale * (-ln eps) ** (1/shape))``.

    A component almost never works this long (probability ``eps`` per renewal), so the exact
    model lumps every age at or above the cap into one state whose hazard is ``h(cap)``.
    """
    return max(1, int(math.ceil(scale * (-math.log(eps)) ** (1.0 / shape) - 1e-12)))


def one_minus_eta(f: int, age: int) -> float:
    """The per-step maintenance reward ``1 - eta`` for failure step ``f`` and age ``age``.

    ``eta = (f - age) / (f + age)`` if ``f > age`` and 1 otherwise, so ``1 - eta = 2 age / (f + age)``
    for a working component (0 for a new one, close to 1 just before it fails) and 0 for a
    failed one (a corrective repair earns nothing).
    """
    if f > age:
        return 2.0 * age / (f + age)
    return 0.0


def expected_one_minus_eta(age: int, shape: float, scale: float, tail_eps: float = 1e-15) -> float:
    """``E[1 - eta | f > age]``: the expected maintenance reward of a working component of this age.

    The agent sees the age but not the failure step ``f``; given the component still works,
    ``f`` follows the discretized law conditioned on ``f > age``. The sum runs until the
    remaining survival is below ``tail_eps`` relative to ``S(age)``.
    """
    if age <= 0:
        return 0.0
    log_s_age = float(log_survival(age, shape, scale))
    # Last step needed: S(n) / S(age) <= tail_eps  <=>  (n/scale)^k >= (age/scale)^k - ln(tail_eps).
    n_max = int(math.ceil(scale * ((age / scale) ** shape - math.log(tail_eps)) ** (1.0 / shape))) + 1
    f = np.arange(age + 1, n_max + 1, dtype=np.float64)
    # P(f = n | f > age) = exp(logS(n-1) - logS(age)) - exp(logS(n) - logS(age)).
    cond = np.exp(log_survival(f - 1, shape, scale) - log_s_age) - np.exp(log_survival(f, shape, scale) - log_s_age)
    return float(np.sum(cond * 2.0 * age / (f + age)))


def sample_failure_step(rng: np.random.Generator, shape: float, scale: float) -> int:
    """Draw a failure step ``f = ceil(X)``, ``X ~ Weibull(shape, scale)``, by inversion (``f >= 1``)."""
    u = 1.0 - rng.random()  # in (0, 1]
    x = scale * (-math.log(u)) ** (1.0 / shape)
    return max(1, math.ceil(x))
