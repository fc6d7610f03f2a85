"""One agent class per algorithm, made from its base: only the algorithm's name and docstring differ."""

from __future__ import annotations


def agent_class(base: type, name: str, algo: str, doc: str) -> type:
    """The subclass ``name`` of ``base`` that drives algorithm ``algo`` (importable and picklable by name)."""
    return type(name, (base,), {"algo": algo, "__doc__": doc, "__module__": base.__module__, "__qualname__": name})
