"""Gymnasium environments that carry their exact model, Markov-chain presets, and the registry.

Every tabular environment here is a :class:`TabularEnv` that samples its steps from a
:class:`~bellmanrl.mdp.TabularMDP`. :func:`make` is the one door to every environment (ours,
any Gymnasium id, ``module:Env-vN`` ids, instances, factories; see :mod:`bellmanrl.envs.resolve`),
:func:`model_of` the one reader of an environment's exact model, and :func:`make_mdp` returns
a model without building an environment where it can. Applications (the maintenance family)
register their environments with :mod:`bellmanrl.envs.registry` themselves.

>>> from bellmanrl.envs import make, make_mdp
>>> mdp = make_mdp("bellmanrl/FrozenLake-v0", map_name="4x4", is_slippery=True)
>>> env = make("bellmanrl/FrozenLake-v0")
>>> env.unwrapped.mdp.n_states
16
"""

from __future__ import annotations

import functools

from bellmanrl.envs.chains import weather, weather_windy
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
from bellmanrl.envs.rooms import FiveRoomsEnv, five_rooms_mdp
from bellmanrl.envs.registry import (
    CHAIN_PRESETS,
    ENV_SPECS,
    PARALLEL_ENVS,
    list_envs,
    register_chain,
    make_parallel,
    register_env,
    register_parallel,
    unknown,
)
from bellmanrl.envs.resolve import (
    MODEL_SUFFIXES,
    CliValue,
    EnvModel,
    import_gym_packages,
    make,
    make_mdp,
    model_of,
    resolve_id,
)
from bellmanrl.envs.resolve import _is_file_name as is_file_name
from bellmanrl.envs.tabular_env import TabularEnv

__all__ = [
    "CHAIN_PRESETS",
    "ENV_SPECS",
    "PARALLEL_ENVS",
    "BlackjackEnv",
    "ChangingMazeEnv",
    "DynaMazeEnv",
    "FiveRoomsEnv",
    "FrozenLakeEnv",
    "GridWorldEnv",
    "RobotGrid3x3Env",
    "RussellNorvig4x3Env",
    "OneStateEnv",
    "RandomWalkEnv",
    "SuttonGrid4x4Env",
    "TabularEnv",
    "CliValue",
    "EnvModel",
    "MODEL_SUFFIXES",
    "import_gym_packages",
    "list_envs",
    "model_of",
    "resolve_id",
    "make",
    "make_chain",
    "make_mdp",
    "make_parallel",
    "register_env",
    "register_parallel",
]

# ---------------------------------------------------------------------- registrations
register_chain("Weather", weather, "Markov chain: sunny, rainy, cloudy (the lecture's weather example)")
register_chain("WeatherWindy", weather_windy, "Markov chain: cloudy, rainy, windy (the lecture's second weather example)")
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
    "Russell & Norvig's 4x3 world: +1/-1 exits, moves 0.8/0.1/0.1, living reward -0.04 "
    "(terminal_utilities=true: the book's utility convention)",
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
    "Robot on nine locations L1..L9 with internal walls and a goal (default L9, as in the notes), deterministic",
    mdp_factory=robot_grid_mdp,
    max_episode_steps=100,
)
register_env(
    "bellmanrl/FiveRooms-v0",
    "bellmanrl.envs.rooms:FiveRoomsEnv",
    "The notes' five rooms: doors 0-4, 1-3, 1-5, 2-3, 3-4, 4-5, reward 100 for getting out to 5, gamma 0.8",
    mdp_factory=five_rooms_mdp,
    max_episode_steps=100,
)


def make_chain(name: str):
    """A :class:`~bellmanrl.mdp.chain.MarkovChain` preset by name (``"Weather"``) or from a file."""
    spec = CHAIN_PRESETS.get(name)
    if spec is not None:
        return spec.factory()
    if is_file_name(name):
        from bellmanrl.mdp.io import load_chain

        return load_chain(name)
    raise unknown(name, list(CHAIN_PRESETS), what="Markov chain")


# Importing these modules registers their environments (Blackjack; RandomWalk, OneState, the Dyna mazes).
from bellmanrl.envs.blackjack import BlackjackEnv  # noqa: E402
from bellmanrl.envs.sutton_barto import ChangingMazeEnv, DynaMazeEnv, OneStateEnv, RandomWalkEnv  # noqa: E402
