"""Sutton & Barto's small problems for learning methods, as exact models: random walks, the one-state
MDP of the infinite-variance example, and the Dyna maze.

- :func:`random_walk_mdp` -- Example 6.2 (5 states, A..E, +1 on the right) and Example 7.1
  (19 states, -1 on the left, +1 on the right): a Markov reward process, one action "step"
  that moves left or right with probability 1/2, starting in the middle.
- :func:`one_state_mdp` -- Example 5.5 / Fig. 5.4: one state, ``left`` returns to it with 0.9
  and ends with +1 with 0.1, ``right`` ends with 0. The target policy "always left" has value 1;
  ordinary importance sampling from the uniform behaviour policy has infinite variance.
- :func:`dyna_maze_mdp` -- Example 8.1: a 6 x 9 maze with obstacles, reward +1 at the goal,
  gamma 0.95.
- :class:`ChangingMazeEnv` -- Fig. 8.4's blocking maze and Fig. 8.5's shortcut maze, whose wall
  changes after a number of steps (no fixed model: for Dyna-Q+).

Each is registered as its own environment id (``bellmanrl/RandomWalk-v0``,
``bellmanrl/OneState-v0``, ``bellmanrl/DynaMaze-v0``, ``bellmanrl/BlockingMaze-v0``,
``bellmanrl/ShortcutMaze-v0``).
"""

from __future__ import annotations

import gymnasium
import numpy as np

from bellmanrl.envs.gridworld import gridworld_mdp
from bellmanrl.envs.registry import register_env
from bellmanrl.envs.tabular_env import TabularEnv
from bellmanrl.errors import ConfigError
from bellmanrl.mdp.model import TabularMDP

__all__ = ["CHANGING_MAZES", "ChangingMazeEnv", "DYNA_MAZE", "DynaMazeEnv", "OneStateEnv", "RandomWalkEnv", "dyna_maze_mdp", "one_state_mdp",
           "random_walk_mdp", "random_walk_values"]


def random_walk_mdp(n_states: int = 5, left_reward: float = 0.0, right_reward: float = 1.0,
                    gamma: float = 1.0) -> TabularMDP:
    """A random walk over ``n_states`` non-terminal states between two terminals (Examples 6.2 and 7.1).

    States ``0..n-1`` are the walk (labelled A, B, ... for n <= 26), ``n`` the left end and ``n + 1``
    the right end; every episode starts in the middle state ``n // 2``. One action moves left or
    right with probability 1/2; leaving past either end pays ``left_reward`` or ``right_reward``.
    """
    if isinstance(n_states, bool) or not isinstance(n_states, (int, np.integer)) or n_states < 1 or n_states % 2 == 0:
        raise ConfigError(f"n_states must be a positive odd integer (the walk starts in the middle), got {n_states!r}")
    n = int(n_states)
    S = n + 2
    P = np.zeros((S, 1, S))
    R = np.zeros((S, 1, S))
    for s in range(n):
        left, right = (s - 1 if s > 0 else n), (s + 1 if s < n - 1 else n + 1)
        P[s, 0, left] += 0.5
        P[s, 0, right] += 0.5
        if s == 0:
            R[s, 0, n] = left_reward
        if s == n - 1:
            R[s, 0, n + 1] = right_reward
    P[n, 0, n] = P[n + 1, 0, n + 1] = 1.0
    initial = np.zeros(S)
    initial[n // 2] = 1.0
    labels = [chr(ord("A") + i) for i in range(n)] if n <= 26 else [str(i + 1) for i in range(n)]
    return TabularMDP(P, R, gamma, terminal=[n, n + 1], initial=initial, state_labels=labels + ["left", "right"],
                      action_labels=["step"], name=f"RandomWalk {n}")


def random_walk_values(n_states: int = 5, left_reward: float = 0.0, right_reward: float = 1.0) -> np.ndarray:
    """True values of the walk's states at gamma = 1: linear from the left reward to the right one
    (Example 6.2: 1/6, 2/6, ..., 5/6; Example 7.1: -18/20, ..., 18/20)."""
    k = np.arange(1, n_states + 1) / (n_states + 1.0)
    return left_reward + (right_reward - left_reward) * k


def one_state_mdp(gamma: float = 1.0) -> TabularMDP:
    """Example 5.5: state 0 (``s``) and a terminal state 1; actions 0 ``left`` and 1 ``right`` (see module)."""
    P = np.zeros((2, 2, 2))
    R = np.zeros((2, 2, 2))
    P[0, 0, 0], P[0, 0, 1], R[0, 0, 1] = 0.9, 0.1, 1.0
    P[0, 1, 1] = 1.0
    P[1, :, 1] = 1.0
    return TabularMDP(P, R, gamma, terminal=[1], initial=[1.0, 0.0], state_labels=["s", "end"],
                      action_labels=["left", "right"], name="One state (Example 5.5)")


#: Example 8.1's maze: start S, goal G, obstacles #.
DYNA_MAZE = (
    ".......#G",
    "..#....#.",
    "S.#....#.",
    "..#......",
    ".....#...",
    ".........",
)


def dyna_maze_mdp(gamma: float = 0.95) -> TabularMDP:
    """The Dyna maze of Example 8.1: 47 cells, deterministic moves, +1 on reaching G, gamma 0.95."""
    return gridworld_mdp(DYNA_MAZE, rewards={"G": 1.0}, gamma=gamma, name="Dyna maze")


class RandomWalkEnv(TabularEnv):
    """Random walk between two terminals (Sutton & Barto Examples 6.2 and 7.1), one action.

    ## Description
    ``n_states`` states in a row (5: A..E), start in the middle; each step moves left or right
    with probability 1/2. See :func:`random_walk_mdp`.

    ## Rewards
    ``left_reward`` (0) leaving on the left, ``right_reward`` (+1) on the right, 0 otherwise.

    ## Version history
    - v0: first version.
    """

    def __init__(self, render_mode: str | None = None, n_states: int = 5, left_reward: float = 0.0,
                 right_reward: float = 1.0, gamma: float = 1.0) -> None:
        super().__init__(random_walk_mdp(n_states, left_reward, right_reward, gamma), render_mode=render_mode)


class OneStateEnv(TabularEnv):
    """One state, two actions: Sutton & Barto Example 5.5, the infinite variance of ordinary importance sampling.

    ## Description
    ``left`` (0) stays with probability 0.9 and ends with +1 with 0.1; ``right`` (1) ends with 0.

    ## Version history
    - v0: first version.
    """

    def __init__(self, render_mode: str | None = None, gamma: float = 1.0) -> None:
        super().__init__(one_state_mdp(gamma), render_mode=render_mode)


class DynaMazeEnv(TabularEnv):
    """The Dyna maze (Sutton & Barto Example 8.1): 6 x 9 grid, obstacles, +1 at the goal, gamma 0.95.

    ## Description
    Moves left, down, right, up are deterministic; obstacles and edges leave the agent in place.

    ## Version history
    - v0: first version.
    """

    def __init__(self, render_mode: str | None = None, gamma: float = 0.95) -> None:
        super().__init__(dyna_maze_mdp(gamma), render_mode=render_mode)


def _changing_maze(wall: str) -> tuple[str, ...]:
    """The 6 x 9 map of Figs. 8.4 and 8.5 with ``wall`` as its fourth row (the two mazes differ only there)."""
    return ("........G", ".........", ".........", wall, ".........", "...S.....")


#: Fig. 8.4's blocking maze and Fig. 8.5's shortcut maze: (map before, map after the change).
CHANGING_MAZES = {
    "blocking": (_changing_maze("########."), _changing_maze(".########")),
    "shortcut": (_changing_maze(".########"), _changing_maze(".#######.")),
}


class ChangingMazeEnv(gymnasium.Env):
    """A maze that changes after a number of steps (Sutton & Barto Fig. 8.4 blocking, Fig. 8.5 shortcut).

    ## Description
    A 6 x 9 grid, start S, goal G (+1, then a new episode), a wall across the fourth row. After
    ``change_after`` steps (counted over all episodes since construction) the wall changes: the
    *blocking* maze closes the short way round on the right and opens one on the left; the
    *shortcut* maze keeps the long way open and opens a short one on the right. Dyna-Q+'s
    exploration bonus is for this: a model learned before the change goes stale.

    ## Spaces
    Observation ``Discrete(54)``, every cell row by row (wall cells are never entered); action
    ``Discrete(4)``: 0 left, 1 down, 2 right, 3 up. Deterministic moves.

    ## Starting state
    Always S. A reset with a seed starts a new run (the step count, and so the map, start over);
    one without continues the run.

    ## Model
    None exposed: the dynamics change during a run, so no fixed model describes it (learners take
    the generic path, and their discount is not the model's: the book's 0.95 must be asked for,
    ``--gamma 0.95``).

    ## Version history
    - v0: first version.
    """

    metadata = {"render_modes": []}

    def __init__(self, kind: str = "shortcut", change_after: int | None = None) -> None:
        if kind not in CHANGING_MAZES:
            raise ConfigError(f"kind must be one of {', '.join(CHANGING_MAZES)}, got {kind!r}")
        before, after = CHANGING_MAZES[kind]
        self.change_after = int(change_after if change_after is not None else (1000 if kind == "blocking" else 3000))
        self._walls = (before, after)  # both maps number all 54 cells; wall cells are never entered
        self.observation_space = gymnasium.spaces.Discrete(54)
        self.action_space = gymnasium.spaces.Discrete(4)
        self.total_steps = 0
        self.s = 0

    def _phase(self) -> int:
        return 1 if self.total_steps >= self.change_after else 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:  # a seeded reset starts a new run: the maze is back to its first map
            self.total_steps = 0
        self.s = 5 * 9 + 3
        return self.s, {}

    def step(self, action: int):
        a = int(action)
        if not 0 <= a < 4:
            raise ConfigError(f"action {action!r} is not in 0..3")
        grid = self._walls[self._phase()]
        r, c = divmod(self.s, 9)
        dr, dc = ((0, -1), (1, 0), (0, 1), (-1, 0))[a]
        r2, c2 = r + dr, c + dc
        if 0 <= r2 < 6 and 0 <= c2 < 9 and grid[r2][c2] != "#":
            self.s = r2 * 9 + c2
        self.total_steps += 1
        terminated = grid[self.s // 9][self.s % 9] == "G"
        return self.s, 1.0 if terminated else 0.0, terminated, False, {}


register_env("bellmanrl/RandomWalk-v0", "bellmanrl.envs.sutton_barto:RandomWalkEnv",
             "Random walk (Sutton & Barto Examples 6.2 and 7.1): n states, start in the middle, +1 on the right",
             mdp_factory=random_walk_mdp, max_episode_steps=1000)
register_env("bellmanrl/OneState-v0", "bellmanrl.envs.sutton_barto:OneStateEnv",
             "One state, left loops or ends with +1, right ends (Example 5.5: infinite-variance importance sampling)",
             mdp_factory=one_state_mdp, max_episode_steps=1000)
register_env("bellmanrl/DynaMaze-v0", "bellmanrl.envs.sutton_barto:DynaMazeEnv",
             "The Dyna maze (Sutton & Barto Example 8.1): 6x9 grid with obstacles, +1 at the goal, gamma 0.95",
             mdp_factory=dyna_maze_mdp, max_episode_steps=2000)
register_env("bellmanrl/BlockingMaze-v0", "bellmanrl.envs.sutton_barto:ChangingMazeEnv",
             "Blocking maze (Sutton & Barto Fig. 8.4): the short way is walled off after 1000 steps (no fixed model)",
             kwargs={"kind": "blocking"})
register_env("bellmanrl/ShortcutMaze-v0", "bellmanrl.envs.sutton_barto:ChangingMazeEnv",
             "Shortcut maze (Sutton & Barto Fig. 8.5): a shorter way opens after 3000 steps (no fixed model)",
             kwargs={"kind": "shortcut"})
