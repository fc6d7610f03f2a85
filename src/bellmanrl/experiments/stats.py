"""Moved to :mod:`bellmanrl.stats` (every layer uses the intervals); this name works for one more release."""

import warnings

from bellmanrl.stats import METHODS, Interval, bootstrap_interval, interval, t_interval

__all__ = ["METHODS", "Interval", "bootstrap_interval", "interval", "t_interval"]

warnings.warn("bellmanrl.experiments.stats is now bellmanrl.stats; the old name goes in the next release",
              DeprecationWarning, stacklevel=2)
