"""Learning tests of the policy-gradient family: tiny problems to a threshold, CartPole, determinism.

The tiny problems (SB3's ``tests/test_identity.py`` is the idea) are built here:

* ``Identity``: the observation is a one-hot state out of 3, drawn at random each step; the
  reward is 1 when the action names the state. 8 steps then termination: optimum 8, a
  uniform-random policy gets 8/3.
* ``ContinuousIdentity``: the observation is x ~ U(-1, 1); the reward is -(a - x)^2 for a
  one-dimensional action. 8 steps: optimum 0, the initial (mean-zero) policy about -2.7.

Thresholds are checked with the deterministic policy that ``make_policy`` rebuilds from the
final checkpoint state, on fresh seeded episodes.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from bellmanrl.deep import a2c, actor_critic, ppo, reinforce


class Identity(gym.Env):
    """Name the state you see: one-hot of 3 states, 8 steps, reward 1 per correct action."""

    def __init__(self, n: int = 3, length: int = 8, render_mode=None):
        self.n, self.length = n, length
        self.observation_space = gym.spaces.Box(0.0, 1.0, (n,), np.float32)
        self.action_space = gym.spaces.Discrete(n)

    def _obs(self):
        return np.eye(self.n, dtype=np.float32)[self.state]  # one-hot

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.state = int(self.np_random.integers(self.n))
        return self._obs(), {}

    def step(self, action):
        r = float(int(action) == self.state)
        self.t += 1
        self.state = int(self.np_random.integers(self.n))
        return self._obs(), r, self.t >= self.length, False, {}


class ContinuousIdentity(gym.Env):
    """Say the number you see: x ~ U(-1, 1), reward -(a - x)^2, 8 steps."""

    def __init__(self, length: int = 8, render_mode=None):
        self.length = length
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.x = self.np_random.uniform(-1, 1, 1).astype(np.float32)
        return self.x.copy(), {}

    def step(self, action):
        r = -float((float(np.asarray(action).reshape(-1)[0]) - float(self.x[0])) ** 2)
        self.t += 1
        self.x = self.np_random.uniform(-1, 1, 1).astype(np.float32)
        return self.x.copy(), r, self.t >= self.length, False, {}


gym.register("bellmanrl-test/PGIdentity-v0", entry_point=Identity)
gym.register("bellmanrl-test/PGContinuousIdentity-v0", entry_point=ContinuousIdentity)


def evaluate(module, config, result, episodes: int = 10, seed: int = 12345) -> float:
    """Mean return of the deterministic policy of ``result`` on fresh episodes."""
    act = module.make_policy(result.state, config)
    env = gym.make(config.env_id)
    total = 0.0
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done = False
        while not done:
            obs, r, term, trunc, _ = env.step(act(obs[None], True)[0])
            total += r
            done = term or trunc
    env.close()
    return total / episodes


DISCRETE = "bellmanrl-test/PGIdentity-v0"
CONTINUOUS = "bellmanrl-test/PGContinuousIdentity-v0"

CASES = {
    "ppo": (ppo, dict(n_envs=4, n_steps=32, batch_size=64, n_epochs=4, learning_rate=3e-3, lr_schedule="constant",
                      clip_schedule="constant", hidden=(32,)), 2_000),
    "a2c": (a2c, dict(n_envs=8, n_steps=8, learning_rate=3e-3, optimizer="adam", normalize_advantage=True,
                      hidden=(32,)), 3_000),
    "a2c-nstep": (a2c, dict(n_envs=8, n_steps=8, returns="nstep", n_step=3, learning_rate=3e-3, optimizer="adam",
                            normalize_advantage=True, hidden=(32,)), 3_000),
    "reinforce": (reinforce, dict(n_envs=8, batch_episodes=8, learning_rate=1e-2, hidden=(32,)), 3_000),
    # normalize=False: a normalized batch already subtracts its own mean, which would hide the baseline
    "reinforce-mean-total": (reinforce, dict(n_envs=8, batch_episodes=8, baseline="mean", returns="total",
                                             normalize_advantage=False, learning_rate=1e-2, hidden=(32,)), 4_000),
    "actor-critic": (actor_critic, dict(n_envs=4, learning_rate=3e-3, value_learning_rate=3e-3, hidden=(32,)),
                     2_000),
}


@pytest.mark.parametrize("name", list(CASES))
def test_learns_identity_discrete(name):
    module, kwargs, steps = CASES[name]
    config = module.Config(env_id=DISCRETE, total_timesteps=steps, seed=0, **kwargs)
    result = module.train(config)
    assert result.steps >= steps
    assert evaluate(module, config, result) >= 7.5  # optimum 8, random 8/3


@pytest.mark.parametrize("name", ["ppo", "a2c", "reinforce", "actor-critic"])
def test_learns_identity_continuous(name):
    module, kwargs, steps = CASES[name]
    kwargs = dict(kwargs)
    config = module.Config(env_id=CONTINUOUS, total_timesteps=2 * steps, seed=0, **kwargs)
    result = module.train(config)
    assert evaluate(module, config, result) >= -0.25  # optimum 0, the initial policy about -2.7


def test_ppo_cartpole_reaches_195_with_zoo_hyperparameters():
    # rl-baselines3-zoo's CartPole-v1 PPO (the Config defaults) with a 40k-step budget instead of
    # 100k (the schedules anneal over the 40k). Seeds 0, 1 and 2 all evaluate at 500 here; PPO on
    # CartPole is not monotone in the budget (a seed can reach 400 and fall back to under 200), so
    # the test fixes the seed and the budget.
    config = ppo.Config(env_id="CartPole-v1", total_timesteps=40_000, seed=1)
    result = ppo.train(config)
    assert evaluate(ppo, config, result, episodes=10) >= 195.0


@pytest.mark.parametrize("module", [ppo, a2c, reinforce, actor_critic], ids=lambda m: m.NAME)
def test_same_seed_same_returns_other_seed_other_returns(module):
    kwargs = dict(env_id="CartPole-v1", total_timesteps=1_500)
    r1 = module.train(module.Config(seed=3, **kwargs)).episode_returns
    r2 = module.train(module.Config(seed=3, **kwargs)).episode_returns
    r3 = module.train(module.Config(seed=4, **kwargs)).episode_returns
    assert len(r1) > 5
    np.testing.assert_array_equal(r1, r2)
    assert len(r1) != len(r3) or not np.array_equal(r1, r3)
