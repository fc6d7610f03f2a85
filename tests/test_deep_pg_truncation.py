"""Time limits: a truncated episode bootstraps from V(last real obs), a terminated one does not.

The environment is built for it. ``Counter`` pays 1 per step whatever the action and observes
``t / 4``. Two registrations:

* ``PGCounterTruncated``: the episode never terminates; a TimeLimit cuts it after 4 steps.
  The process really is infinite, so the true value of every state is ``1 / (1 - gamma) = 10``
  for ``gamma = 0.9``; an algorithm that treats the cut like a termination learns at most
  ``1 + .9 + .81 + .729 = 3.439`` instead.
* ``PGCounterTerminated``: the same rewards, but the episode *terminates* after 4 steps, so
  ``V(t=0) = 3.439`` and ``V(t=3) = 1``; an algorithm that bootstraps here would learn 10.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from bellmanrl.deep import a2c, actor_critic, ppo, reinforce
from bellmanrl.deep.envs import EpisodeStats, make_envs, space_info
from bellmanrl.deep.networks import ActorCritic
from bellmanrl.deep.rollout import Rollout, collect_rollout
from bellmanrl.deep.run import Run

L = 4
GAMMA = 0.9
V_INFINITE = 1.0 / (1.0 - GAMMA)  # 10
V_FOUR = sum(GAMMA**k for k in range(L))  # 3.439


class Counter(gym.Env):
    """Reward 1 per step; observation t / 4; terminates after 4 steps only if ``terminate``."""

    def __init__(self, terminate: bool = False, render_mode=None):
        self.terminate = terminate
        self.observation_space = gym.spaces.Box(0.0, 10.0, (1,), np.float32)
        self.action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0], np.float32), {}

    def step(self, action):
        self.t += 1
        return np.array([self.t / L], np.float32), 1.0, self.terminate and self.t >= L, False, {}


TRUNCATED = "bellmanrl-test/PGCounterTruncated-v0"
TERMINATED = "bellmanrl-test/PGCounterTerminated-v0"
gym.register(TRUNCATED, entry_point=Counter, max_episode_steps=L)
gym.register(TERMINATED, entry_point=Counter, kwargs={"terminate": True})


class ValueIsHundredTimesObs(ActorCritic):
    """A 'critic' with V(s) = 100 * obs, so the test can see which observation was valued."""

    def value(self, obs):
        return 100.0 * obs[:, 0]


@pytest.mark.parametrize("env_id, expect_trunc", [(TRUNCATED, 1.0), (TERMINATED, 0.0)])
def test_rollout_values_the_real_last_observation(env_id, expect_trunc):
    envs, obs = make_envs(env_id, 2, seed=0)
    model = ValueIsHundredTimesObs(*space_info(envs)[:3], hidden=(4,))
    buf = Rollout.empty(6, 2, 1, True, 2)
    obs, _ = collect_rollout(envs, model, buf, obs, torch.Generator().manual_seed(0), EpisodeStats(2), Run(None), 0)
    # steps 0..5 see t = 0,1,2,3 | 0,1; step 3 ends the episode (the env returns the reset obs 0)
    np.testing.assert_array_equal(buf.truncated[:, 0], [0, 0, 0, expect_trunc, 0, 0])
    np.testing.assert_array_equal(buf.terminated[:, 0], [0, 0, 0, 1 - expect_trunc, 0, 0])
    nxt = buf.next_values()[:, 0]
    # V(s_{t+1}) = 100 * (t+1)/4; at the cut it is V(final obs) = 100, not V(reset obs) = 0
    np.testing.assert_allclose(nxt[:3], [25.0, 50.0, 75.0])
    assert nxt[4] == pytest.approx(25.0) and nxt[5] == pytest.approx(50.0)  # last_values: obs 2/4
    if expect_trunc:
        assert nxt[3] == pytest.approx(100.0)
    from bellmanrl.deep import policy_gradient_math as pgm

    _, ret = pgm.gae(buf.rewards, buf.values.numpy(), buf.next_values(), buf.terminated, buf.truncated, GAMMA, 1.0)
    # return at t=0: 1 + .9 + .81 + .729 (+ .9^4 * 100 when truncated)
    assert ret[0, 0] == pytest.approx(V_FOUR + expect_trunc * GAMMA**4 * 100.0, rel=1e-5)
    envs.close()


def _critic_value(module, config, result, t: int) -> float:
    info = space_info(make_envs(config.env_id, 1, 0)[0])
    model = module.build_model(config, info)
    model.load_state_dict(result.state["model"])
    with torch.no_grad():
        return float(model.value(torch.tensor([[t / L]])))


LEARNERS = {
    "ppo": (ppo, dict(n_envs=4, n_steps=16, batch_size=64, n_epochs=10, gae_lambda=0.95, learning_rate=3e-3,
                      lr_schedule="constant", clip_schedule="constant", hidden=(16,)), 4_000),
    "a2c": (a2c, dict(n_envs=4, n_steps=8, learning_rate=1e-2, optimizer="adam", hidden=(16,)), 6_000),
    "actor-critic": (actor_critic, dict(n_envs=4, value_learning_rate=1e-2, hidden=(16,)), 2_000),
    "reinforce": (reinforce, dict(n_envs=4, batch_episodes=4, value_learning_rate=2e-2, hidden=(16,)), 4_000),
}


@pytest.mark.parametrize("name", list(LEARNERS))
def test_critic_bootstraps_at_truncation_not_at_termination(name):
    module, kwargs, steps = LEARNERS[name]
    trunc_cfg = module.Config(env_id=TRUNCATED, total_timesteps=steps, gamma=GAMMA, seed=0, **kwargs)
    term_cfg = module.Config(env_id=TERMINATED, total_timesteps=steps, gamma=GAMMA, seed=0, **kwargs)
    v_trunc = _critic_value(module, trunc_cfg, module.train(trunc_cfg), 0)
    v_term = _critic_value(module, term_cfg, module.train(term_cfg), 0)
    # the bootstrapped critic still oscillates a little around 10 after these short runs (the
    # values seen are 9.0 to 10.4); treating the cut as an end would give at most 3.44
    assert v_trunc == pytest.approx(V_INFINITE, rel=0.25)
    assert v_term == pytest.approx(V_FOUR, rel=0.1)  # bootstrapping at the end would give about 10


def test_rollout_batch_rows_are_step_major_and_seed_rows_match_seed_major():
    from bellmanrl.deep.rollout import seed_major

    T, N = 3, 4
    buf = Rollout.empty(T, N, 2, True, 3)
    buf.obs[:] = torch.arange(T * N * 2, dtype=torch.float32).reshape(T, N, 2)
    buf.actions[:] = torch.arange(T * N).reshape(T, N)
    adv = np.arange(T * N, dtype=np.float64).reshape(T, N) / 8
    ret = -adv
    b = buf.batch(adv, ret)
    assert b.obs.shape == (T * N, 2) and b.actions.shape == (T * N,)
    # row t*N + i is env i at step t
    assert b.actions[1 * N + 2] == buf.actions[1, 2] and torch.equal(b.obs[2 * N + 3], buf.obs[2, 3])
    assert b.advantages.dtype == torch.float32 and b.advantages[1 * N + 2] == pytest.approx(adv[1, 2])
    assert b.returns[1 * N + 2] == pytest.approx(ret[1, 2])
    per_seed = buf.batch(adv, ret, seeds=2)  # two seeds of two envs each
    assert per_seed.obs.shape == (2, T * 2, 2)
    assert torch.equal(per_seed.actions, seed_major(buf.actions, 2))
    assert torch.equal(per_seed.advantages, torch.from_numpy(seed_major(adv, 2).astype(np.float32)))
    assert per_seed.actions[1, 0] == buf.actions[0, 2]  # seed 1's first env is column 2
