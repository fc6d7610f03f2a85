"""DQN learns: exact values on environments built for one property, a corridor, CartPole.

* Truncation bootstrap: a two-state loop whose every step ends the episode. Truncated, DQN
  must learn the infinite-horizon values Q(A) = 1/(1-g^2), Q(B) = g/(1-g^2) (it bootstraps
  from the *real* next state, info["final_obs"]); terminated, Q(A) = 1, Q(B) = 0.
  Bootstrapping from the reset observation instead would give 1.5 / 0.5 (g = 0.5).
* A short corridor learned to its optimal return in seconds; CartPole-v1 >= 195.
* Determinism (same seed -> identical episode returns), the flags (double, dueling, n-step,
  PER) each learn the corridor.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from bellmanrl.deep import dqn
from bellmanrl.deep.envs import make_vec_env, real_next_obs
from bellmanrl.deep.evaluation import run_episodes


class TwoStateLoop(gym.Env):
    """States A, B (one-hot obs). A -> B pays 1, B -> A pays 0; every step ends the episode."""

    def __init__(self, end: str = "truncated"):
        self.observation_space = gym.spaces.Box(0.0, 1.0, (2,), np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self.end = end
        self.s = 0

    def _obs(self):
        return np.eye(2, dtype=np.float32)[self.s]  # one-hot

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = int(self.np_random.integers(2))
        return self._obs(), {}

    def step(self, action):
        reward = 1.0 if self.s == 0 else 0.0
        self.s = 1 - self.s
        return self._obs(), reward, self.end == "terminated", self.end == "truncated", {}


class Corridor(gym.Env):
    """Cells 0..4, start at 0, goal 4 (terminal); -1 per step; truncated after 20 steps."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(0.0, 1.0, (5,), np.float32)
        self.action_space = gym.spaces.Discrete(2)

    def _obs(self):
        return np.eye(5, dtype=np.float32)[self.pos]  # one-hot

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = 0, 0
        return self._obs(), {}

    def step(self, action):
        self.pos = max(0, self.pos - 1) if action == 0 else self.pos + 1
        self.t += 1
        return self._obs(), -1.0, self.pos == 4, self.t >= 20 and self.pos != 4, {}


def _q_values(state, config, obs):
    q = dqn.build_q(config, tuple(state["obs_shape"]), int(state["n_actions"]))
    q.load_state_dict(state["model"])
    with torch.no_grad():
        return q(torch.as_tensor(obs)).numpy()


def test_vector_env_hands_the_real_final_observation_not_the_reset_one():
    envs = make_vec_env("loop", 3, env_fn=lambda: TwoStateLoop("truncated"))
    obs, _ = envs.reset(seed=3)
    nxt, r, term, trunc, info = envs.step(np.zeros(3, dtype=np.int64))
    real = real_next_obs(nxt, term, trunc, info)
    assert trunc.all() and not term.any()
    np.testing.assert_array_equal(real, 1.0 - obs)  # the state the step really led to
    np.testing.assert_array_equal(r, obs[:, 0])  # reward 1 exactly where we started in A
    envs.close()


@pytest.mark.parametrize("end, expect", [("truncated", (4 / 3, 2 / 3)), ("terminated", (1.0, 0.0))])
def test_truncated_episodes_bootstrap_terminated_do_not(end, expect):
    cfg = dqn.Config(env_id="loop", total_timesteps=2000, seed=0, gamma=0.5, learning_rate=3e-3, batch_size=64,
                     buffer_size=2000, learning_starts=200, train_freq=1, gradient_steps=1, target_update_interval=100,
                     exploration_initial_eps=1.0, exploration_final_eps=1.0, hidden=(16,), loss="mse", log_interval=3000)
    res = dqn.train(cfg, env_fn=lambda: TwoStateLoop(end))
    q = _q_values(res.state, cfg, np.eye(2, dtype=np.float32))
    np.testing.assert_allclose(q, np.array([[expect[0]] * 2, [expect[1]] * 2]), atol=0.06)


CORRIDOR = dict(env_id="corridor", total_timesteps=2000, seed=0, gamma=0.9, learning_rate=3e-3, batch_size=32,
                buffer_size=5000, learning_starts=300, train_freq=2, gradient_steps=1, target_update_interval=100,
                exploration_fraction=0.5, exploration_final_eps=0.05, hidden=(32,), log_interval=2500)


@pytest.mark.parametrize("flags", [{}, {"double": True, "dueling": True}, {"n_step": 3}, {"prioritized": True}],
                         ids=["plain", "double-dueling", "n-step", "prioritized"])
def test_dqn_learns_the_corridor_to_its_optimal_return(flags):
    cfg = dqn.Config(**{**CORRIDOR, **flags})
    res = dqn.train(cfg, env_fn=Corridor)
    rets, _ = run_episodes(dqn.make_policy(res.state, cfg), "corridor", 3, 0, env_fn=Corridor)
    assert rets == [-4.0, -4.0, -4.0]


def test_same_seed_same_returns_other_seed_other_returns():
    base = dict(env_id="CartPole-v1", total_timesteps=1500, learning_starts=300, train_freq=4, gradient_steps=1,
                batch_size=32, hidden=(32,), target_update_interval=200, learning_rate=1e-3, log_interval=2500)
    a = dqn.train(dqn.Config(**base, seed=7))
    b = dqn.train(dqn.Config(**base, seed=7))
    c = dqn.train(dqn.Config(**base, seed=8))
    assert a.episode_returns.size > 10
    np.testing.assert_array_equal(a.episode_returns, b.episode_returns)
    np.testing.assert_array_equal(a.episode_steps, b.episode_steps)
    for k in a.state["model"]:
        torch.testing.assert_close(a.state["model"][k], b.state["model"][k], rtol=0, atol=0)
    assert not np.array_equal(a.episode_returns[: c.episode_returns.size], c.episode_returns[: a.episode_returns.size])


#: The zoo settings with a 64-64 net and 30k of the zoo's 50k steps (seed 0: greedy evaluation 308 here).
CARTPOLE = dict(env_id="CartPole-v1", total_timesteps=30_000, seed=0, learning_rate=2.3e-3, batch_size=64,
                buffer_size=30_000, learning_starts=1000, gamma=0.99, target_update_interval=10, train_freq=256,
                gradient_steps=128, exploration_fraction=0.16, exploration_final_eps=0.04, hidden=(64, 64))


@pytest.mark.slow
def test_dqn_reaches_195_on_cartpole_within_a_fixed_budget():
    cfg = dqn.Config(**CARTPOLE)
    res = dqn.train(cfg)
    rets, _ = run_episodes(dqn.make_policy(res.state, cfg), "CartPole-v1", 10, 10_000)
    assert np.mean(rets) >= 195.0, rets
