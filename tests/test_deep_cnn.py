"""DQN with the small CNN on image observations: a corridor seen as pictures is learned to its optimum."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from test_deep_dqn_learning import Corridor

from bellmanrl.deep import dqn
from bellmanrl.deep.evaluation import run_episodes
from bellmanrl.deep.networks import QNetwork, SmallCNN


class ImageCorridor(Corridor):
    """The corridor of ``test_deep_dqn_learning`` (cells 0..4, goal 4, -1 a step) seen as a picture.

    The observation is a (1, 36, 36) uint8 image: a white vertical band over the agent's cell
    (36 is the smallest side the Nature-DQN body accepts).
    """

    def __init__(self):
        super().__init__()
        self.observation_space = gym.spaces.Box(0, 255, (1, 36, 36), np.uint8)

    def _obs(self):
        img = np.zeros((1, 36, 36), np.uint8)
        img[0, :, 7 * self.pos: 7 * self.pos + 7] = 255
        return img


def test_small_cnn_shapes_and_scaling():
    body = SmallCNN((4, 84, 84))
    x = torch.full((2, 4, 84, 84), 255, dtype=torch.uint8)
    assert body(x).shape == (2, 512)
    q = QNetwork((1, 36, 36), 3)
    assert q(torch.zeros(5, 1, 36, 36, dtype=torch.uint8)).shape == (5, 3)
    # uint8 input is scaled to [0, 1] inside: 255 as uint8 equals 255.0 as float
    torch.testing.assert_close(q(torch.full((1, 1, 36, 36), 255, dtype=torch.uint8)), q(torch.full((1, 1, 36, 36), 255.0)))


def assert_dqn_learns_image_corridor(env_id: str, env_fn, obs_shape: list[int]) -> None:
    """DQN with the CNN, 1,500 steps on an image corridor: the observation shape it records and
    three greedy episodes that each take the shortest path (return -4)."""
    cfg = dqn.Config(env_id=env_id, total_timesteps=1500, seed=0, gamma=0.9, learning_rate=1e-3,
                     batch_size=32, buffer_size=2000, learning_starts=300, train_freq=4, gradient_steps=1,
                     target_update_interval=100, exploration_fraction=0.5, exploration_final_eps=0.05,
                     log_interval=5000)
    res = dqn.train(cfg, env_fn=env_fn)
    assert res.state["obs_shape"] == obs_shape
    rets, _ = run_episodes(dqn.make_policy(res.state, cfg), env_id, 3, 0, env_fn=env_fn)
    assert rets == [-4.0, -4.0, -4.0]


def test_dqn_with_the_cnn_learns_the_image_corridor():
    assert_dqn_learns_image_corridor("image-corridor", ImageCorridor, [1, 36, 36])
