"""Observations deep agents take: images channels-last or first to the CNN in every algorithm,
Discrete one-hot, Dict/Tuple flattened, anything else refused in one line before training."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from test_deep_cnn import assert_dqn_learns_image_corridor
from test_deep_dqn_learning import Corridor

from bellmanrl.deep import a2c, dqn, ppo, reinforce
from bellmanrl.deep.envs import make_vec_env, prepare_observations
from bellmanrl.deep.evaluation import exact_report, run_episodes
from bellmanrl.deep.networks import SmallCNN, image_layout
from bellmanrl.errors import SpaceError


class HWCCorridor(Corridor):
    """The corridor (cells 0..4, goal 4, -1 a step) seen as a (36, 36, 3) uint8 picture, channels last."""

    def __init__(self):
        super().__init__()
        self.observation_space = spaces.Box(0, 255, (36, 36, 3), np.uint8)

    def _obs(self):
        img = np.zeros((36, 36, 3), np.uint8)
        img[:, 7 * self.pos: 7 * self.pos + 7, :] = 255
        return img


class DiscreteCorridor(Corridor):
    """The corridor with its cell index as a ``Discrete(5)`` observation."""

    def __init__(self):
        super().__init__()
        self.observation_space = spaces.Discrete(5)

    def _obs(self):
        return int(self.pos)


class DictCorridor(Corridor):
    """The corridor observed as ``{"cell": Discrete(5), "t": Box(1)}``."""

    def __init__(self):
        super().__init__()
        self.observation_space = spaces.Dict({"cell": spaces.Discrete(5), "t": spaces.Box(0, 20, (1,), np.float32)})

    def _obs(self):
        return {"cell": int(self.pos), "t": np.array([0.0], np.float32)}


def test_image_layout_follows_the_smallest_axis():
    assert image_layout((84, 84, 4)) == ((4, 84, 84), True)
    assert image_layout((4, 84, 84)) == ((4, 84, 84), False)
    hwc, chw = SmallCNN((36, 36, 3)), SmallCNN((3, 36, 36))
    chw.load_state_dict(hwc.state_dict())
    x = torch.randint(0, 256, (2, 36, 36, 3), dtype=torch.uint8)
    torch.testing.assert_close(hwc(x), chw(x.permute(0, 3, 1, 2)))
    torch.testing.assert_close(hwc(x.reshape(2, -1).float()), hwc(x))  # flat input, same layout


def test_dqn_learns_a_channels_last_image_env():
    assert_dqn_learns_image_corridor("hwc-corridor", HWCCorridor, [36, 36, 3])


def test_ppo_learns_a_channels_last_image_env_with_the_cnn():
    cfg = ppo.Config(env_id="hwc-corridor", total_timesteps=2048, seed=0, n_envs=4, n_steps=64, batch_size=64,
                     n_epochs=4, learning_rate=1e-3, gamma=0.9)
    res = ppo.train(cfg, env_fn=HWCCorridor)
    act = ppo.make_policy(res.state, cfg)  # rebuilt from the checkpoint's spaces, no env id needed
    rets, _ = run_episodes(act, "hwc-corridor", 3, 0, env_fn=HWCCorridor)
    assert rets == [-4.0, -4.0, -4.0]


@pytest.mark.parametrize("module", [a2c, reinforce])
def test_every_policy_gradient_algorithm_puts_images_through_the_cnn(module):
    cfg = module.Config(env_id="hwc-corridor", total_timesteps=64, seed=0, n_envs=2)
    res = module.train(cfg, env_fn=HWCCorridor)
    body = "trunk.conv" if module is a2c else "actor.0.conv"  # A2C's heads share one CNN, REINFORCE has an actor only
    assert any(k.startswith(body) for k in res.state["model"])  # the CNN body, not an MLP on pixels
    assert res.state["spaces"]["image"] == [36, 36, 3]


def test_ppo_learns_a_discrete_observation_env_one_hot():
    envs = make_vec_env("x", 2, env_fn=DiscreteCorridor)
    assert envs.single_observation_space.shape == (5,)
    o, _ = envs.reset(seed=0)
    np.testing.assert_array_equal(o[0], [1, 0, 0, 0, 0])
    cfg = ppo.Config(env_id="discrete-corridor", total_timesteps=4096, seed=0, n_envs=4, n_steps=64, batch_size=64,
                     n_epochs=4, learning_rate=3e-3, gamma=0.9)
    res = ppo.train(cfg, env_fn=DiscreteCorridor)
    rets, _ = run_episodes(ppo.make_policy(res.state, cfg), "discrete-corridor", 3, 0, env_fn=DiscreteCorridor)
    assert rets == [-4.0, -4.0, -4.0]


def test_dict_observations_are_flattened_and_images_inside_refused():
    env = prepare_observations(DictCorridor())
    o, _ = env.reset(seed=0)
    assert o.shape == (6,) and o[:5].tolist() == [1, 0, 0, 0, 0]

    class ImageInDict(Corridor):
        def __init__(self):
            super().__init__()
            self.observation_space = spaces.Dict({"img": spaces.Box(0, 255, (36, 36, 3), np.uint8)})

    with pytest.raises(SpaceError, match="holding an image"):
        prepare_observations(ImageInDict())

    class TextObs(Corridor):
        def __init__(self):
            super().__init__()
            self.observation_space = spaces.Text(5)

    with pytest.raises(SpaceError, match="not supported by deep agents"):
        ppo.train(ppo.Config(env_id="text", total_timesteps=64), env_fn=TextObs)


def test_exact_report_scores_the_greedy_policy_on_frozenlake():
    env = gym.make("FrozenLake-v1", is_slippery=False)
    # a "network" that walks the safe path of the 4x4 map: down, down, right, down, right, right
    safe = np.zeros(16, dtype=int)
    safe[[0, 4, 8, 9, 13, 14]] = [1, 1, 2, 1, 2, 2]

    def act(obs, deterministic=True):
        return safe[np.argmax(obs, axis=1)]

    cfg = dqn.Config(env_id="FrozenLake-v1", env_kwargs={"is_slippery": False})
    rep = exact_report(act, cfg, env=env)
    assert rep["value"] == pytest.approx(1.0) and rep["optimal"] == pytest.approx(1.0) and rep["share"] == 1.0
    rep = exact_report(lambda obs, d=True: np.zeros(len(obs), int), cfg)  # always left: never reaches the goal
    assert rep["value"] == 0.0 and rep["regret"] == pytest.approx(1.0)
