"""Gymnasium environments that carry their exact model, Markov-chain presets, and the registry.

Every tabular environment here is a :class:`TabularEnv` that samples its steps from a
:class:`~bellmanrl.mdp.TabularMDP`; :func:`make_mdp` returns that model without building an
environment, :func:`make` the environment (``gymnasium.make`` with named errors and the
right time limit).

>>> from bellmanrl.envs import make, make_mdp
>>> mdp = make_mdp("bellmanrl/FrozenLake-v0", map_name="4x4", is_slippery=True)
>>> env = make("bellmanrl/FrozenLake-v0")
>>> env.unwrapped.mdp.n_states
16
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import gymnasium

import bellmanrl.envs.chains  # noqa: F401  (registers the chain presets)
from bellmanrl.envs.frozen_lake import FrozenLakeEnv, frozen_lake_mdp, frozen_lake_steps
from bellmanrl.envs.gridworld import (
    GridWorldEnv,
    RobotGrid3x3Env,
    RussellNorvig4x3Env,
    SuttonGrid4x4Env,
    gridworld_mdp,
    parse_grid,
    robot_grid_mdp,
    russell_norvig_mdp,
    sutton_grid_mdp,
)
from bellmanrl.envs.registry import (
    CHAIN_PRESETS,
    ENV_SPECS,
    PARALLEL_ENVS,
    check_kwargs,
    list_envs,
    make_parallel,
    register_env,
    register_parallel,
    unknown,
)
from bellmanrl.envs.tabular_env import TabularEnv
from bellmanrl.errors import ConfigError

__all__ = [
    "CHAIN_PRESETS",
    "ENV_SPECS",
    "PARALLEL_ENVS",
    "FrozenLakeEnv",
    "GridWorldEnv",
    "RobotGrid3x3Env",
    "RussellNorvig4x3Env",
    "SuttonGrid4x4Env",
    "TabularEnv",
    "list_envs",
    "make",
    "make_chain",
    "make_mdp",
    "make_parallel",
    "register_env",
    "register_parallel",
]

#: Suffixes :func:`make_mdp` and :func:`make_chain` read as model files instead of ids.
MODEL_SUFFIXES = (".json", ".toml", ".npz")

# ---------------------------------------------------------------------- registrations
register_env(
    "bellmanrl/FrozenLake-v0",
    "bellmanrl.envs.frozen_lake:FrozenLakeEnv",
    "Cross a slippery frozen lake to the goal without falling in a hole (4x4, 8x8, custom or random maps)",
    mdp_factory=frozen_lake_mdp,
    max_episode_steps=100,
    steps_for=frozen_lake_steps,
)
register_env(
    "bellmanrl/FrozenLake8x8-v0",
    "bellmanrl.envs.frozen_lake:FrozenLakeEnv",
    "FrozenLake on Gymnasium's 8x8 map, 200-step time limit",
    mdp_factory=functools.partial(frozen_lake_mdp, map_name="8x8"),
    max_episode_steps=200,
    kwargs={"map_name": "8x8"},
)

register_env(
    "bellmanrl/GridWorld-v0",
    "bellmanrl.envs.gridworld:GridWorldEnv",
    "General grid world: solid cells, terminal rewards, living reward, slip noise, walls",
    mdp_factory=gridworld_mdp,
    max_episode_steps=100,
    steps_for=lambda grid=("...+", ".#.-", "S..."), **_: max(100, 4 * sum(map(len, parse_grid(grid)))),
)
register_env(
    "bellmanrl/RussellNorvig4x3-v0",
    "bellmanrl.envs.gridworld:RussellNorvig4x3Env",
    "Russell & Norvig's 4x3 world: +1/-1 exits, moves 0.8/0.1/0.1, living reward -0.04",
    mdp_factory=russell_norvig_mdp,
    max_episode_steps=100,
)
register_env(
    "bellmanrl/SuttonGrid4x4-v0",
    "bellmanrl.envs.gridworld:SuttonGrid4x4Env",
    "Sutton & Barto's 4x4 grid (Example 4.1): corners terminal, -1 per move, deterministic",
    mdp_factory=sutton_grid_mdp,
    max_episode_steps=100,
)
register_env(
    "bellmanrl/RobotGrid3x3-v0",
    "bellmanrl.envs.gridworld:RobotGrid3x3Env",
    "Robot on nine locations L1..L9 with internal walls and a goal (default L7), deterministic",
    mdp_factory=robot_grid_mdp,
    max_episode_steps=100,
)


def _is_file_name(name: str) -> bool:
    return str(name).lower().endswith(MODEL_SUFFIXES) or Path(str(name)).is_file()


def make(env_id: str, **kwargs: Any) -> gymnasium.Env:
    """``gymnasium.make(env_id, **kwargs)`` with named errors and argument-aware time limits.

    Unknown ids raise :class:`~bellmanrl.errors.UnknownEnvironmentError` naming close matches;
    a keyword the environment does not take raises :class:`~bellmanrl.errors.ConfigError`.
    For FrozenLake the time limit follows the map (100 steps for 4x4, 200 for 8x8) unless
    ``max_episode_steps`` is given.
    """
    registry = gymnasium.envs.registration.registry
    if env_id not in registry:
        if env_id in PARALLEL_ENVS:
            raise ConfigError(f"{env_id} is a parallel (multi-agent) environment: build it with make_parallel({env_id!r})")
        raise unknown(env_id, list(registry))
    gym_spec = registry[env_id]
    own = ENV_SPECS.get(env_id)
    env_kwargs = {k: v for k, v in kwargs.items() if k not in {"max_episode_steps", "disable_env_checker"}}
    entry = gym_spec.entry_point
    if isinstance(entry, str):
        entry = gymnasium.envs.registration.load_env_creator(entry)
    check_kwargs(entry, env_kwargs, env_id)
    if own is not None and own.steps_for is not None and "max_episode_steps" not in kwargs:
        model_kwargs = {**gym_spec.kwargs, **env_kwargs}
        model_kwargs.pop("render_mode", None)
        kwargs["max_episode_steps"] = own.steps_for(**model_kwargs)
    return gymnasium.make(env_id, **kwargs)


def make_mdp(env_id: str, **kwargs: Any):
    """The exact :class:`~bellmanrl.mdp.TabularMDP` of a registered environment (or a model file).

    ``env_id`` is a bellmanrl id (``"bellmanrl/FrozenLake-v0"``), a Gymnasium toy-text id whose
    environment has a ``P`` table (``"FrozenLake-v1"``, ``"Taxi-v3"``, ...), or the path of a
    model file (``.json``, ``.toml``, ``.npz``; see :mod:`bellmanrl.mdp.io`). Every form takes
    ``gamma=`` to set the discount.
    """
    own = ENV_SPECS.get(env_id)
    if own is not None and own.mdp_factory is not None:
        check_kwargs(own.mdp_factory, kwargs, env_id)
        return own.mdp_factory(**kwargs)
    if _is_file_name(env_id):
        from bellmanrl.mdp.io import load_model

        gamma = kwargs.pop("gamma", None)
        if kwargs:
            raise ConfigError(f"a model file takes no arguments but gamma; got {', '.join(kwargs)}")
        mdp = load_model(env_id)
        return mdp if gamma is None else mdp.with_gamma(gamma)
    registry = gymnasium.envs.registration.registry
    if env_id not in registry:
        raise unknown(env_id, list(registry))
    gamma = kwargs.pop("gamma", None)
    env = make(env_id, **kwargs)
    base = env.unwrapped
    mdp = getattr(base, "mdp", None)
    if mdp is None and isinstance(getattr(base, "P", None), dict):
        from bellmanrl.mdp.model import TabularMDP

        extra = {}
        if getattr(base, "initial_state_distrib", None) is not None:  # toy-text start distribution
            extra["initial"] = base.initial_state_distrib
        mdp = TabularMDP.from_gymnasium(
            base.P, base.observation_space.n, base.action_space.n, 1.0 if gamma is None else gamma, name=env_id, **extra
        )
        gamma = None
    env.close()
    if mdp is None:
        raise ConfigError(f"{env_id} has no exact tabular model (no .mdp and no P table)")
    return mdp if gamma is None else mdp.with_gamma(gamma)


def make_chain(name: str):
    """A :class:`~bellmanrl.mdp.chain.MarkovChain` preset by name (``"Weather"``) or from a file."""
    spec = CHAIN_PRESETS.get(name)
    if spec is not None:
        return spec.factory()
    if _is_file_name(name):
        from bellmanrl.mdp.io import load_chain

        return load_chain(name)
    raise unknown(name, list(CHAIN_PRESETS), what="Markov chain")


import bellmanrl.maintenance.registration  # noqa: E402,F401  (registers the maintenance environments)
import bellmanrl.envs.blackjack  # noqa: E402,F401  (registers bellmanrl/Blackjack-v0)
import bellmanrl.envs.sutton_barto  # noqa: E402,F401  (registers RandomWalk, OneState, DynaMaze)
