"""Environments as trials use them: checked by id, their exact model read once per process, an instance per thread."""

from __future__ import annotations

import threading
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

from bellmanrl.envs.resolve import EnvModel


def check_env(env_id: str, gym_packages=()) -> None:
    """Raise :class:`UnknownEnvironmentError` (with close matches) unless ``env_id`` resolves
    through the one door (:func:`bellmanrl.envs.resolve_id`)."""
    from bellmanrl.envs import resolve_id

    resolve_id(env_id, gym_packages)


@lru_cache(maxsize=16)
def _env_model_cached(env_id: str, kwargs_items: tuple, packages: tuple) -> EnvModel:
    from bellmanrl.envs import make, model_of

    env = make(env_id, gym_packages=packages, **dict(kwargs_items))
    try:
        found = model_of(env)
        if found is not None:
            return found
        spec = getattr(env, "spec", None)
        horizon = getattr(spec, "max_episode_steps", None) if spec is not None else None
        return EnvModel(None, horizon, False)
    finally:
        env.close()


def env_model(env_id: str, env_kwargs: Mapping[str, Any] | None = None, gym_packages=()) -> EnvModel:
    """The exact model (``mdp`` is ``None`` without one) and time limit of an environment,
    read by :func:`bellmanrl.envs.model_of` and cached per process."""
    items = tuple(sorted((k, _hashable(v)) for k, v in dict(env_kwargs or {}).items()))
    return _env_model_cached(env_id, items, tuple(gym_packages or ()))


_ENVS = threading.local()


def env_instance(env_id: str, env_kwargs: Mapping[str, Any] | None = None, gym_packages=()):
    """One environment instance per thread and arguments, reused across seeds and trials.

    Every run resets it with its own seed, so reuse changes no number; it saves rebuilding
    environments whose construction is expensive. Per thread, because an environment is
    stateful and Optuna's ``n_jobs`` runs trials in threads.
    """
    from bellmanrl.envs import make

    items = tuple(sorted((k, _hashable(v)) for k, v in dict(env_kwargs or {}).items()))
    cache = getattr(_ENVS, "cache", None)
    if cache is None:
        cache = _ENVS.cache = {}
    key = (env_id, items, tuple(gym_packages or ()))
    if key not in cache:
        cache[key] = make(env_id, gym_packages=gym_packages, **dict(items))
    return cache[key]


def _hashable(v: Any) -> Any:
    if isinstance(v, list):
        return tuple(_hashable(x) for x in v)
    if isinstance(v, dict):
        return tuple(sorted((k, _hashable(x)) for k, x in v.items()))
    return v


__all__ = ["check_env", "env_instance", "env_model"]
