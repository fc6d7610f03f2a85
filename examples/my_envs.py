"""A user's own Gymnasium environment, registered on import: what "bring your own env" means.

``bellmanrl train ppo --env examples.my_envs:WindyCorridor-v0`` imports this module (it
registers ``WindyCorridor-v0``) and trains on it, as ``gymnasium.make`` does with the same
``module:id`` form; ``--gym-packages examples.my_envs`` does the same for every command.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class WindyCorridor(gym.Env):
    """Walk right along a corridor of ``length`` cells to the exit; a gust blows you back.

    ## Spaces
    Observation: the cell, as ``Box(0, 1, (length,))`` one-hot (``discrete=True``: ``Discrete(length)``).
    Actions: ``Discrete(2)``, 0 left and 1 right.

    ## Dynamics and rewards
    Start in cell 0. With probability ``wind`` a step to the right is blown one cell left
    instead. Reaching the last cell pays +1 and ends the episode; every other step costs
    ``step_cost``. The constructor takes no ``render_mode``: bellmanrl builds it anyway.
    """

    def __init__(self, length: int = 6, wind: float = 0.2, step_cost: float = 0.01, discrete: bool = False):
        if length < 2:
            raise ValueError(f"length must be at least 2, got {length}")
        self.length, self.wind, self.step_cost, self.discrete = length, wind, step_cost, discrete
        self.observation_space = spaces.Discrete(length) if discrete else spaces.Box(0.0, 1.0, (length,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.cell = 0

    def _obs(self):
        if self.discrete:
            return self.cell
        o = np.zeros(self.length, np.float32)
        o[self.cell] = 1.0
        return o

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.cell = 0
        return self._obs(), {}

    def step(self, action):
        move = 1 if action == 1 else -1
        if move == 1 and self.np_random.random() < self.wind:
            move = -1
        self.cell = int(np.clip(self.cell + move, 0, self.length - 1))
        done = self.cell == self.length - 1
        return self._obs(), 1.0 if done else -self.step_cost, done, False, {}


gym.register("WindyCorridor-v0", entry_point=WindyCorridor, max_episode_steps=100)
