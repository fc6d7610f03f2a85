"""Vectorized environments for the deep learners: creation, seeding, autoreset, episode stats.

All deep algorithms use :func:`make_vec_env`, a ``gymnasium.vector.SyncVectorEnv`` in
**SAME_STEP** autoreset mode: when an episode ends, ``step`` returns the first observation of
the next episode in ``obs`` and the real last observation in ``info["final_obs"]``. Every
returned step is then a real transition; :func:`real_next_obs` puts the final observations
back so that a truncated episode bootstraps from where it actually stopped.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from bellmanrl.errors import ConfigError, UnknownEnvironmentError


def _ensure_registered() -> None:
    """Import bellmanrl's own environments so their ids (e.g. bellmanrl/MaintenanceVector-v0) exist."""
    import bellmanrl.envs  # noqa: F401


def check_env_id(env_id: str) -> None:
    """Raise :class:`UnknownEnvironmentError` (one clear line) if gymnasium does not know ``env_id``."""
    import gymnasium as gym

    _ensure_registered()
    if env_id not in gym.registry:
        close = [k for k in gym.registry if k.split("-")[0].lower() == env_id.split("-")[0].lower()]
        hint = f"; did you mean {', '.join(sorted(close)[:4])}?" if close else ""
        raise UnknownEnvironmentError(f"unknown environment id {env_id!r}{hint}")


def make_env(env_id: str, render_mode: str | None = None, env_kwargs: dict[str, Any] | None = None,
             wrappers: list[Callable] | None = None):
    """One gymnasium environment (errors from gymnasium become bellmanrl errors)."""
    import gymnasium as gym

    check_env_id(env_id)
    try:
        env = gym.make(env_id, render_mode=render_mode, **(env_kwargs or {}))
    except gym.error.DependencyNotInstalled as exc:
        raise UnknownEnvironmentError(f"environment {env_id!r} needs a package that is not installed: {exc}") from exc
    except TypeError as exc:
        raise ConfigError(f"bad keyword for environment {env_id!r}: {exc}") from exc
    for w in wrappers or []:
        env = w(env)
    return env


def make_vec_env(env_id: str, n_envs: int = 1, seed: int | None = None, env_kwargs: dict | None = None,
                 env_fn: Callable | None = None):
    """``n_envs`` copies of ``env_id`` in one SyncVectorEnv (SAME_STEP autoreset).

    ``env_fn`` (a zero-argument factory) replaces ``gym.make`` -- tests use it for
    environments built for them. The envs are not reset here: call :func:`reset` with a seed.
    """
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    if n_envs < 1:
        raise ConfigError(f"n_envs must be >= 1, got {n_envs}")
    if env_fn is None:
        make_env(env_id, env_kwargs=env_kwargs).close()  # fail early with one clear line
        env_fn = lambda: make_env(env_id, env_kwargs=env_kwargs)  # noqa: E731
    return SyncVectorEnv([env_fn for _ in range(n_envs)], autoreset_mode=AutoresetMode.SAME_STEP)


def reset(envs, seed: int) -> np.ndarray:
    """Reset with seeds ``seed, seed+1, ...`` (one per env) and seed the action space too."""
    obs, _ = envs.reset(seed=int(seed))
    envs.action_space.seed(int(seed))
    return obs


def real_next_obs(next_obs: np.ndarray, terminated: np.ndarray, truncated: np.ndarray, info: dict) -> np.ndarray:
    """``next_obs`` with the rows of finished episodes replaced by their real final observation."""
    done = terminated | truncated
    if not done.any():
        return next_obs
    out = next_obs.copy()
    final = info["final_obs"]
    for i in np.flatnonzero(done):
        out[i] = final[i]
    return out


class EpisodeStats:
    """Running return and length per env; ``update`` yields the episodes that just ended."""

    def __init__(self, n_envs: int):
        self.returns = np.zeros(n_envs, dtype=np.float64)
        self.lengths = np.zeros(n_envs, dtype=np.int64)

    def update(self, rewards: np.ndarray, done: np.ndarray) -> list[tuple[float, int]]:
        self.returns += rewards
        self.lengths += 1
        if not done.any():
            return []
        ended = [(float(self.returns[i]), int(self.lengths[i])) for i in np.flatnonzero(done)]
        self.returns[done] = 0.0
        self.lengths[done] = 0
        return ended

    def reset(self) -> None:
        self.returns[:] = 0.0
        self.lengths[:] = 0


def episode_seed(seed: int, step: int) -> int:
    """The env seed used when (re)starting at global ``step``: the run seed at step 0."""
    return int(seed) if step == 0 else int(np.random.SeedSequence([int(seed), int(step)]).generate_state(1)[0])
