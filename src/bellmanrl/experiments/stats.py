"""95% intervals over seeds, as small pure functions.

A comparison of learners is a statement about the mean over seeds, and a mean over five
seeds without an interval says little. Two intervals are offered:

- :func:`t_interval` -- the Student-t interval ``mean +/- t_{n-1, 0.975} * s / sqrt(n)``
  (exact when per-seed results are normal; the default, since it is honest for small n);
- :func:`bootstrap_interval` -- the percentile bootstrap (Efron & Tibshirani 1993, ch. 13):
  the 2.5% and 97.5% quantiles of the means of resamples drawn with replacement. It makes no
  normality assumption but is too narrow for very few seeds.

Both return an :class:`Interval` that states its method, so every table can say which one it
shows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats as _sps

from bellmanrl.errors import ConfigError

#: Interval methods accepted by :func:`interval`.
METHODS = ("t", "bootstrap")


@dataclass(frozen=True)
class Interval:
    """A two-sided confidence interval for a mean over seeds."""

    mean: float
    """Sample mean of the per-seed values."""
    low: float
    """Lower end of the interval."""
    high: float
    """Upper end of the interval."""
    n: int
    """Number of values (seeds)."""
    method: str
    """``"t"`` or ``"bootstrap"``."""
    confidence: float = 0.95
    """Nominal coverage."""

    @property
    def half_width(self) -> float:
        """Half the width: the ``+/-`` of a table (symmetric for the t interval only)."""
        return (self.high - self.low) / 2.0

    def describe(self) -> str:
        """``"t-based 95%"`` or ``"bootstrap 95%"``: the words a table header needs."""
        name = "t-based" if self.method == "t" else "percentile bootstrap"
        return f"{name} {self.confidence:.0%}"


def _values(values) -> np.ndarray:
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0:
        raise ConfigError("an interval needs at least one value")
    if not np.all(np.isfinite(x)):
        raise ConfigError(f"interval values must be finite, got {x.tolist()}")
    return x


def _check_confidence(confidence: float) -> float:
    c = float(confidence)
    if not (0.0 < c < 1.0):
        raise ConfigError(f"confidence must lie in (0, 1), got {confidence}")
    return c


def t_interval(values, confidence: float = 0.95) -> Interval:
    """Student-t interval for the mean: ``mean +/- t_{n-1,(1+c)/2} * s / sqrt(n)``.

    ``s`` is the sample standard deviation (``ddof=1``). With one value the interval is
    infinite on both sides: one seed says nothing about spread.
    """
    x = _values(values)
    c = _check_confidence(confidence)
    n, mean = x.size, float(x.mean())
    if n == 1:
        return Interval(mean, -np.inf, np.inf, 1, "t", c)
    sem = float(x.std(ddof=1)) / np.sqrt(n)
    half = float(_sps.t.ppf(0.5 + c / 2.0, df=n - 1)) * sem
    return Interval(mean, mean - half, mean + half, n, "t", c)


def bootstrap_interval(
    values, rng: np.random.Generator, confidence: float = 0.95, n_resamples: int = 10_000
) -> Interval:
    """Percentile-bootstrap interval for the mean.

    Draws ``n_resamples`` resamples of size n with replacement using ``rng`` and returns the
    ``(1-c)/2`` and ``(1+c)/2`` quantiles (linear interpolation) of their means.
    """
    x = _values(values)
    c = _check_confidence(confidence)
    if n_resamples < 1:
        raise ConfigError(f"n_resamples must be at least 1, got {n_resamples}")
    idx = rng.integers(0, x.size, size=(int(n_resamples), x.size))
    means = x[idx].mean(axis=1)
    low, high = np.quantile(means, [0.5 - c / 2.0, 0.5 + c / 2.0])
    return Interval(float(x.mean()), float(low), float(high), x.size, "bootstrap", c)


def interval(values, method: str = "t", confidence: float = 0.95, seed: int = 0) -> Interval:
    """The interval named by ``method`` (``"t"`` or ``"bootstrap"``, seeded by ``seed``)."""
    if method == "t":
        return t_interval(values, confidence)
    if method == "bootstrap":
        return bootstrap_interval(values, np.random.default_rng(seed), confidence)
    raise ConfigError(f"unknown interval method {method!r}; choose one of {', '.join(METHODS)}")
