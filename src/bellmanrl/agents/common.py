"""What a saved agent records of the environment it learned on, for deep and tabular agents alike."""

from __future__ import annotations

from typing import Any


def recorded_env(built: Any) -> tuple[str, bool, dict[str, Any]]:
    """``(id, registered, kwargs)`` of a built environment.

    ``id`` is its spec's id where it has one (``registered`` true: the one door rebuilds it),
    else the class name. ``kwargs`` are the spec's keyword arguments that ``config.toml`` can
    hold (plain values; ``render_mode`` left out), so that a saved agent evaluates later on the
    same environment, ``is_slippery=False`` included.
    """
    spec = getattr(built, "spec", None)
    if spec is None or not spec.id:
        return type(getattr(built, "unwrapped", built)).__name__, False, {}
    kwargs = {k: v for k, v in (spec.kwargs or {}).items() if k != "render_mode" and _plain(v)}
    return spec.id, True, kwargs


def _plain(value: Any) -> bool:
    """Whether ``value`` can be written to TOML and read back the same."""
    if isinstance(value, (str, int, float, bool)):
        return True
    if isinstance(value, (list, tuple)):
        return all(_plain(v) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in value.items())
    return False
