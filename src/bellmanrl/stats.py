"""Intervals of a mean and moving averages: the statistics every table and figure uses.

A comparison of learners is a statement about the mean over seeds, and a mean over five
seeds without an interval says little. Two intervals of one mean are offered:

- :func:`t_interval` -- the Student-t interval ``mean +/- t_{n-1, 0.975} * s / sqrt(n)``
  (exact when per-seed results are normal; the default, since it is honest for small n);
- :func:`bootstrap_interval` -- the percentile bootstrap (Efron & Tibshirani 1993, ch. 13):
  the 2.5% and 97.5% quantiles of the means of resamples drawn with replacement. It makes no
  normality assumption but is too narrow for very few seeds.

Both return an :class:`Interval` that states its method, so every table can say which one it
shows. For curves (one mean per x), :func:`t_half_width` and :func:`mean_band` give the same
Student-t interval column by column, the band clipped to the range the quantity can take
(a probability stays in [0, 1]), and :func:`moving_average` smooths a curve before it is
drawn. Everything here depends on NumPy and SciPy only, so every layer can use it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
    half = float(t_half_width(x, c))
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


def t_half_width(samples, confidence: float = 0.95, axis: int = 0) -> np.ndarray | float:
    """Half-width ``t_{n-1,(1+c)/2} * s / sqrt(n)`` of the Student-t interval of the mean along ``axis``.

    ``s`` is the sample standard deviation (``ddof=1``). With fewer than two values along
    ``axis`` the half-width is infinite: one seed says nothing about spread.
    """
    x = np.asarray(samples, dtype=np.float64)
    c = _check_confidence(confidence)
    n = x.shape[axis] if x.ndim else 1
    if n < 2:
        half = np.full(np.delete(x.shape, axis) if x.ndim else (), np.inf)
    else:
        from scipy.special import stdtrit  # the t quantile (here: scipy.special costs ~0.2 s to import)

        half = stdtrit(n - 1, 0.5 + c / 2.0) * x.std(axis=axis, ddof=1) / np.sqrt(n)
    return float(half) if np.ndim(half) == 0 else half


def mean_band(samples, confidence: float = 0.95, lower: float | None = None,
              upper: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per column of ``(runs, points)`` samples: the mean and its t interval, ``(mean, low, high)``.

    The band is clipped to ``[lower, upper]``, the range the quantity can take (a success
    rate to [0, 1], an error to >= 0): a t interval is symmetric and would otherwise promise
    values that cannot occur. With one run there is no interval and the band is the mean.
    A 1-D input is one run.
    """
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim == 1:
        x = x[None, :]
    m = x.mean(axis=0)
    if x.shape[0] < 2:
        low, high = m.copy(), m.copy()
    else:
        half = t_half_width(x, confidence)
        low, high = m - half, m + half
    if lower is not None or upper is not None:
        low = np.clip(low, lower, upper)
        high = np.clip(high, lower, upper)
    return m, low, high


#: Moving-average modes of :func:`moving_average`.
SMOOTHING_MODES = ("valid", "trailing")


def moving_average(x, window: int, mode: str = "valid") -> np.ndarray:
    """Moving average of ``window`` points along the last axis.

    ``mode="valid"`` keeps only full windows (``length - window + 1`` points; point ``j`` is the
    mean of ``x[j : j + window]``, drawn at x ``j + window``). ``mode="trailing"`` keeps every
    point, point ``j`` the mean of the up to ``window`` points ending at ``j`` (shorter windows
    at the start). A window of 1 or less, or one longer than ``x`` in ``"valid"`` mode,
    returns ``x`` unchanged.
    """
    if mode not in SMOOTHING_MODES:
        raise ConfigError(f"smoothing mode must be one of {', '.join(SMOOTHING_MODES)}, got {mode!r}")
    x = np.asarray(x, dtype=np.float64)
    w = int(window)
    n = x.shape[-1] if x.ndim else 0
    if w <= 1 or n == 0 or (mode == "valid" and n < w):
        return x
    c = np.concatenate([np.zeros(x.shape[:-1] + (1,)), np.cumsum(x, axis=-1)], axis=-1)
    if mode == "valid":
        return (c[..., w:] - c[..., :-w]) / w
    end = np.arange(1, n + 1)
    start = np.maximum(end - w, 0)
    return (c[..., end] - c[..., start]) / (end - start)


#: Share of the last episodes whose mean is a run's "final return".
FINAL_FRACTION = 0.1


def final_return(returns, axis: int = -1) -> np.ndarray | float:
    """Mean return of the last 10% of episodes (at least one): what every family calls a run's
    final return (tabular ``final_returns``, the return measure of ``tune`` and ``compare``)."""
    r = np.asarray(returns, dtype=np.float64)
    n = r.shape[axis] if r.ndim else 0
    if n == 0:
        return float("nan")
    tail = max(1, int(n * FINAL_FRACTION))
    out = np.take(r, np.arange(n - tail, n), axis=axis).mean(axis=axis)
    return float(out) if np.ndim(out) == 0 else out
