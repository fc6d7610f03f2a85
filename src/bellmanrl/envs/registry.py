"""Where bellmanrl's environments, chain presets and parallel environments are listed.

Three tables, filled by the modules that define the things they name:

- :data:`ENV_SPECS`: Gymnasium environments registered through :func:`register_env` (which
  also calls ``gymnasium.register``), with a one-line description and, for tabular ones, a
  factory ``mdp_factory(**kwargs) -> TabularMDP`` behind :func:`bellmanrl.envs.make_mdp`.
- :data:`CHAIN_PRESETS`: Markov chains by name (``"Weather"``), behind ``make_chain``.
- :data:`PARALLEL_ENVS`: multi-agent (PettingZoo-style parallel) environments, behind
  :func:`make_parallel`.

This module imports nothing else of :mod:`bellmanrl.envs`, so any family (maintenance, ...)
can register here without an import cycle.
"""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium

from bellmanrl.errors import ConfigError, UnknownEnvironmentError

__all__ = [
    "CHAIN_PRESETS",
    "ENV_SPECS",
    "PARALLEL_ENVS",
    "ChainSpec",
    "EnvSpec",
    "ParallelSpec",
    "check_kwargs",
    "gymnasium_ids",
    "list_envs",
    "make_parallel",
    "register_chain",
    "register_env",
    "register_parallel",
    "unknown",
]

#: Prefix of every environment id bellmanrl registers with Gymnasium.
NAMESPACE = "bellmanrl/"


@dataclass(frozen=True)
class EnvSpec:
    """A registered Gymnasium environment as bellmanrl lists it."""

    id: str
    description: str
    #: ``mdp_factory(**kwargs) -> TabularMDP``, the exact model of a tabular environment.
    mdp_factory: Callable[..., Any] | None = None
    #: Default ``max_episode_steps`` given to Gymnasium (``None``: no time limit).
    max_episode_steps: int | None = None
    #: ``steps_for(**kwargs) -> int | None``: a time limit that depends on the arguments
    #: (FrozenLake's 8x8 map gets 200 steps); :func:`bellmanrl.envs.make` applies it.
    steps_for: Callable[..., int | None] | None = None


@dataclass(frozen=True)
class ParallelSpec:
    """A registered parallel (multi-agent) environment."""

    id: str
    factory: Callable[..., Any]
    description: str


@dataclass(frozen=True)
class ChainSpec:
    """A Markov-chain preset: ``factory() -> MarkovChain``."""

    name: str
    factory: Callable[..., Any]
    description: str


ENV_SPECS: dict[str, EnvSpec] = {}
PARALLEL_ENVS: dict[str, ParallelSpec] = {}
CHAIN_PRESETS: dict[str, ChainSpec] = {}


def register_env(
    env_id: str,
    entry_point: str | Callable[..., Any],
    description: str,
    *,
    mdp_factory: Callable[..., Any] | None = None,
    max_episode_steps: int | None = None,
    steps_for: Callable[..., int | None] | None = None,
    kwargs: dict[str, Any] | None = None,
) -> EnvSpec:
    """Register a Gymnasium environment under ``env_id`` and list it with ``description``.

    Registering the same id twice replaces the entry (Gymnasium warns about re-registration;
    we silence that by removing the old spec first), so modules may be reloaded in tests.
    """
    gymnasium.envs.registration.registry.pop(env_id, None)
    gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=max_episode_steps, kwargs=kwargs or {})
    spec = EnvSpec(env_id, description, mdp_factory, max_episode_steps, steps_for)
    ENV_SPECS[env_id] = spec
    return spec


def register_chain(name: str, factory: Callable[..., Any], description: str) -> ChainSpec:
    """List a Markov-chain preset ``name`` built by ``factory()``."""
    spec = ChainSpec(name, factory, description)
    CHAIN_PRESETS[name] = spec
    return spec


def register_parallel(env_id: str, factory: Callable[..., Any], description: str) -> ParallelSpec:
    """List a parallel (multi-agent) environment: ``make_parallel(env_id, **kw)`` calls ``factory(**kw)``."""
    spec = ParallelSpec(env_id, factory, description)
    PARALLEL_ENVS[env_id] = spec
    return spec


def make_parallel(env_id: str, **kwargs: Any) -> Any:
    """Build a registered parallel environment; unknown ids raise :class:`UnknownEnvironmentError`."""
    spec = PARALLEL_ENVS.get(env_id)
    if spec is None:
        raise unknown(env_id, list(PARALLEL_ENVS), what="parallel environment")
    check_kwargs(spec.factory, kwargs, env_id)
    return spec.factory(**kwargs)


def gymnasium_ids() -> list[str]:
    """Every id in Gymnasium's registry under the ``bellmanrl/`` namespace (ours and other families')."""
    return sorted(k for k in gymnasium.envs.registration.registry if k.startswith(NAMESPACE))


def _description_of(env_id: str) -> str:
    """One line for an id registered straight with Gymnasium: its entry point's docstring."""
    spec = gymnasium.envs.registration.registry[env_id]
    try:
        ep = spec.entry_point
        obj = gymnasium.envs.registration.load_env_creator(ep) if isinstance(ep, str) else ep
        doc = inspect.getdoc(obj) or ""
    except Exception:  # a broken entry point must not break the listing
        doc = ""
    return doc.strip().splitlines()[0] if doc.strip() else "(no description)"


def list_envs() -> list[tuple[str, str]]:
    """Every environment, chain preset and parallel environment, as ``(id, one-line description)``.

    Gymnasium environments come first (sorted by id), then parallel environments, then chain
    presets. Ids registered straight with Gymnasium under ``bellmanrl/`` are included too,
    described by the first line of their class docstring.
    """
    out: list[tuple[str, str]] = []
    for env_id in gymnasium_ids():
        spec = ENV_SPECS.get(env_id)
        out.append((env_id, spec.description if spec else _description_of(env_id)))
    out += [(k, PARALLEL_ENVS[k].description) for k in sorted(PARALLEL_ENVS)]
    out += [(k, CHAIN_PRESETS[k].description) for k in CHAIN_PRESETS]
    return out


def unknown(name: str, known: list[str], what: str = "environment") -> UnknownEnvironmentError:
    """An :class:`UnknownEnvironmentError` naming close matches (difflib, case-insensitive)."""
    lower = {k.lower(): k for k in known}
    close = difflib.get_close_matches(name.lower(), list(lower), n=3, cutoff=0.5)
    # Also match on the part after the namespace, so "FrozenLake" finds "bellmanrl/FrozenLake-v0".
    short = {k.lower().removeprefix(NAMESPACE).split("-v")[0]: k for k in known}
    for hit in difflib.get_close_matches(name.lower().removeprefix(NAMESPACE).split("-v")[0], list(short), n=3, cutoff=0.6):
        if short[hit].lower() not in close:
            close.append(short[hit].lower())
    hint = f"; did you mean {', '.join(repr(lower[c]) for c in close[:3])}?" if close else ""
    return UnknownEnvironmentError(f"unknown {what} {name!r}{hint} (`bellmanrl envs` lists them all)")


def check_kwargs(func: Callable[..., Any], kwargs: dict[str, Any], what: str) -> None:
    """Raise :class:`ConfigError` naming the keyword ``func`` does not take (instead of a TypeError)."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return
    params = sig.parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    allowed = [n for n, p in params.items() if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
    for key in kwargs:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"{what} takes no argument {key!r}{hint}; it takes: {', '.join(allowed) or 'none'}")

