"""Former public names that keep working for one release, with a :class:`DeprecationWarning`.

A renamed function stays callable under its old name: ``compare = renamed(compare_bandits,
"bellmanrl.tabular.bandits.compare")`` calls the new function and warns once per call site
(Python's default filter), naming both, so a script learns the new name before the old one goes.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import Any


def renamed(new: Callable[..., Any], old: str) -> Callable[..., Any]:
    """``new`` under its former dotted name ``old``: the call goes through and warns."""
    message = (f"{old} is now {new.__module__}.{new.__qualname__}; "
               f"the old name will stop working in the next release")

    @functools.wraps(new)
    def alias(*args: Any, **kwargs: Any) -> Any:
        warnings.warn(message, DeprecationWarning, stacklevel=2)
        return new(*args, **kwargs)

    alias.__name__ = alias.__qualname__ = old.rsplit(".", 1)[-1]
    alias.__doc__ = f"Former name of :func:`{new.__module__}.{new.__qualname__}` (deprecated; goes in the next release)."
    return alias


def renamed_attributes(old_to_new: dict[str, str], namespace: dict[str, Any], module: str) -> Callable[[str], Any]:
    """A module ``__getattr__`` that serves each old name of ``old_to_new`` as its new one, and warns.

    ``from bellmanrl.tabular import ALGORITHMS`` then keeps working (with the warning) after the
    module itself only defines the new name; ``namespace`` is the module's ``globals()``.
    """

    def __getattr__(name: str) -> Any:
        new = old_to_new.get(name)
        if new is None:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        warnings.warn(f"{module}.{name} is now {module}.{new}; the old name will stop working in the next release",
                      DeprecationWarning, stacklevel=2)
        return namespace[new]

    return __getattr__
