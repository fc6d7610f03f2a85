"""The notes' five rooms: the worked Q-learning example, rooms 0-4 and the outside 5.

Five rooms of a building, numbered 0 to 4, and the outside, 5 (the goal). Doors join
0-4, 1-3, 1-5, 2-3, 3-4 and 4-5. Action ``j`` means "go through the door to room ``j``";
entering 5 pays 100 and ends the episode, every other move pays 0, gamma 0.8. With the
deterministic update ``q(s, a) <- r + gamma max_a' q(s', a')`` (Q-learning with alpha = 1) the
table fills in as the notes do by hand: ``q(1, 5) = 100``, then ``q(3, 1) = 0.8 * 100 = 80``,
and converges to 100 into the goal, 80 one door further, 64 two doors further (51.2 three).

An action whose door does not exist leaves the agent where it is with reward 0 (the notes'
reward matrix marks it -1, "not allowed"); :func:`door_mask` says which actions are doors, so
tables can show only those.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from bellmanrl.envs.tabular_env import TabularEnv
from bellmanrl.errors import ConfigError
from bellmanrl.mdp.model import TabularMDP

__all__ = ["FIVE_ROOMS_DOORS", "FiveRoomsEnv", "door_mask", "five_rooms_mdp"]

#: The notes' doors (undirected).
FIVE_ROOMS_DOORS = ((0, 4), (1, 3), (1, 5), (2, 3), (3, 4), (4, 5))
N_ROOMS = 6
GOAL = 5


def door_mask(doors: Iterable[tuple[int, int]] = FIVE_ROOMS_DOORS, n_rooms: int = N_ROOMS) -> np.ndarray:
    """``(n_rooms, n_rooms)`` booleans: ``mask[s, j]`` when a door leads from room ``s`` to room ``j``."""
    mask = np.zeros((n_rooms, n_rooms), dtype=bool)
    for d in doors:
        try:
            i, j = (int(x) for x in d)
        except (TypeError, ValueError):
            raise ConfigError(f"a door joins two rooms, like (1, 3); got {d!r}") from None
        if not (0 <= i < n_rooms and 0 <= j < n_rooms) or i == j:
            raise ConfigError(f"door {d!r} must join two different rooms among 0..{n_rooms - 1}")
        mask[i, j] = mask[j, i] = True
    return mask


def five_rooms_mdp(doors: Iterable[tuple[int, int]] = FIVE_ROOMS_DOORS, goal_reward: float = 100.0,
                   gamma: float = 0.8) -> TabularMDP:
    """The five rooms as an exact model: states 0..5, action j = go to room j, 5 terminal.

    Parameters
    ----------
    doors : pairs of rooms
        Undirected doors (default the notes').
    goal_reward : float
        Reward for entering the outside, 5.
    gamma : float
        Discount (0.8 in the notes).
    """
    mask = door_mask(doors)
    S = A = N_ROOMS
    P = np.zeros((S, A, S))
    R = np.zeros((S, A, S))
    for s in range(S):
        for j in range(A):
            target = j if mask[s, j] else s
            P[s, j, target] = 1.0
            if target == GOAL and s != GOAL:
                R[s, j, target] = float(goal_reward)
    initial = np.r_[np.full(GOAL, 1.0 / GOAL), 0.0]
    return TabularMDP(P, R, gamma, terminal=[GOAL], initial=initial,
                      state_labels=[str(i) for i in range(S)], action_labels=[f"to{j}" for j in range(A)],
                      name="five rooms")


class FiveRoomsEnv(TabularEnv):
    """The notes' five rooms: doors 0-4, 1-3, 1-5, 2-3, 3-4, 4-5; reward 100 for getting out to 5.

    ## Description
    Rooms 0..4 and the outside 5. The agent starts in a room drawn uniformly from 0..4 and
    walks through doors until it is outside.

    ## Spaces
    Observation ``Discrete(6)``, the room; action ``Discrete(6)``: go to room ``j``. An action
    without a door leaves the agent in place.

    ## Rewards
    100 on entering 5, else 0. Gamma 0.8 (the notes').

    ## Episode end
    Terminated on reaching 5; truncated by the time limit (100 steps).

    ## Version history
    - v0: first version.
    """

    def __init__(self, render_mode: str | None = None, doors=FIVE_ROOMS_DOORS, goal_reward: float = 100.0,
                 gamma: float = 0.8) -> None:
        super().__init__(five_rooms_mdp(doors, goal_reward, gamma), render_mode=render_mode)
