"""The one way input checks itself: ``need(condition, message)``.

Every algorithm config (tabular, DQN family, policy gradients) validates on construction with
``self.need(...)`` in ``__post_init__`` and raises :class:`~bellmanrl.errors.ConfigError` whose
message starts with the algorithm, so the command line's one error line says which config and
which field was wrong. Configs without an algorithm (maintenance problems, search spaces,
backends) and the parsers that build them call the module-level :func:`need`, which raises the
same way with the message as given (or the named error passed as ``error``).
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import ClassVar

from bellmanrl.errors import BellmanRLError, ConfigError


def need(cond: bool, msg: str, error: type[BellmanRLError] = ConfigError) -> None:
    """Raise ``error(msg)`` unless ``cond``."""
    if not cond:
        raise error(msg)


class Validated:
    """Mixin of the configs: :meth:`need` raises a :class:`ConfigError` prefixed by ``ALGO``."""

    ALGO: ClassVar[str] = ""
    """The algorithm's name, which starts every validation message."""

    def need(self, cond: bool, msg: str) -> None:
        """Raise :class:`ConfigError` with ``msg`` (prefixed by the algorithm) unless ``cond``."""
        need(cond, f"{self.ALGO} config: {msg}" if self.ALGO else msg)


def positive_number(x) -> bool:
    """Whether ``x`` is a finite real number above 0 (a bool is not a number here)."""
    return isinstance(x, Real) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def whole_number(x) -> bool:
    """Whether ``x`` is an integer (Python's or NumPy's; a bool is not one here)."""
    return isinstance(x, Integral) and not isinstance(x, bool)
