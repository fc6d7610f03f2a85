"""Algorithms by name across the families a trial can run: tabular, deep, or the user's own ``module:function``."""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from typing import Any

from bellmanrl.errors import UnknownAlgorithmError


def algorithm_family(algo: str | Callable[..., Any]) -> str:
    """``"custom"``, ``"tabular"`` or ``"deep"``; raises :class:`UnknownAlgorithmError` otherwise."""
    if callable(algo) or (isinstance(algo, str) and ":" in algo):
        return "custom"
    names = known_algorithms()
    key = str(algo).strip().lower().replace("_", "-")
    if key in names["tabular"]:
        return "tabular"
    if key in names["deep"]:
        return "deep"
    every = names["tabular"] + names["deep"]
    raise UnknownAlgorithmError(
        f"unknown algorithm {algo!r}; known: {', '.join(every) or 'none yet'} (or module:function for your own objective)"
    )


def known_algorithms() -> dict[str, list[str]]:
    """Algorithm names by family.

    The deep names are listed whether or not PyTorch is installed: the registry does not import
    torch, only running an algorithm does.
    """
    from bellmanrl.deep.registry import ALGORITHMS as deep
    from bellmanrl.tabular import ALGORITHM_SPECS as tab

    return {"tabular": list(tab), "deep": list(deep)}


def config_fields(algo: str | Callable[..., Any]) -> list[str]:
    """Names of the hyperparameters an algorithm's config accepts (for default spaces)."""
    family = algorithm_family(algo)
    if family == "tabular":
        from bellmanrl.tabular import TabularConfig

        return [f.name for f in dataclasses.fields(TabularConfig)]
    if family == "deep":
        from bellmanrl.deep.registry import get_algorithm

        return [f.name for f in dataclasses.fields(get_algorithm(str(algo)).Config)]
    return []


def load_custom(algo: str | Callable[..., Any]) -> Callable[..., Any]:
    """The callable behind ``"module:function"`` (or ``algo`` itself when it is callable)."""
    if callable(algo):
        return algo
    module_name, _, attr = str(algo).partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise UnknownAlgorithmError(f"cannot import {module_name!r} for objective {algo!r}: {exc}") from None
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise UnknownAlgorithmError(f"{module_name!r} has no {attr!r} (objective {algo!r})")
    if not callable(obj):
        raise UnknownAlgorithmError(f"objective {algo!r} is not callable")
    return obj


__all__ = ["algorithm_family", "config_fields", "known_algorithms", "load_custom"]
