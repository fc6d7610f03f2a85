"""Runs of the policy-gradient family: checkpoint round trip, resume, NaN stop."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch

from bellmanrl.deep import a2c, actor_critic, ppo, reinforce
from bellmanrl.deep.run import Run, load_checkpoint, read_episodes


@pytest.mark.parametrize("module, kwargs", [
    # constant schedules: a linear one depends on total_timesteps, which the resume changes
    (ppo, dict(n_envs=4, n_steps=64, batch_size=64, n_epochs=2, lr_schedule="constant", clip_schedule="constant")),
    (reinforce, dict(n_envs=4, batch_episodes=4)),
    (a2c, dict(n_envs=4)),
    (actor_critic, dict(n_envs=8)),
], ids=lambda x: getattr(x, "NAME", ""))
def test_resume_continues_the_logs_of_an_uninterrupted_run(tmp_path, module, kwargs):
    full_cfg = module.Config(env_id="CartPole-v1", total_timesteps=2_000, seed=1, **kwargs)
    half_cfg = dataclasses.replace(full_cfg, total_timesteps=1_000)
    uninterrupted = module.train(full_cfg)

    run = Run(tmp_path / "run", algo=module.NAME, config=half_cfg, checkpoint_every=0, tensorboard=False)
    first = module.train(half_cfg, run)
    state = load_checkpoint(tmp_path / "run")  # weights-only loading of our own checkpoint
    assert state["step"] == first.steps >= 1_000
    run2, state2, mod2, cfg2 = Run.resume(tmp_path / "run", tensorboard=False)
    assert mod2 is module and cfg2 == half_cfg
    resumed = module.train(dataclasses.replace(cfg2, total_timesteps=2_000), run2, resume_state=state2)

    logged = read_episodes(tmp_path / "run")
    n_first = len(first.episode_returns)
    # the part before the checkpoint is the uninterrupted run's, episode by episode
    np.testing.assert_array_equal(logged["return"][:n_first], uninterrupted.episode_returns[:n_first])
    np.testing.assert_array_equal(logged["step"][:n_first], uninterrupted.episode_steps[:n_first])
    # then the log goes on: no duplicates, no gaps, steps non-decreasing, to the same total
    assert len(logged["return"]) == len(resumed.episode_returns) > n_first
    assert np.all(np.diff(logged["step"]) >= 0)
    assert logged["step"][n_first] > state["step"]
    assert resumed.steps >= 2_000 and abs(resumed.steps - uninterrupted.steps) <= 600


def test_make_policy_round_trip_acts_like_the_trained_model(tmp_path):
    cfg = ppo.Config(env_id="CartPole-v1", total_timesteps=512, n_envs=2, n_steps=128, batch_size=64, n_epochs=1)
    result = ppo.train(cfg, Run(tmp_path / "r", algo="ppo", config=cfg, tensorboard=False))
    act_mem = ppo.make_policy(result.state, cfg)
    act_disk = ppo.make_policy(load_checkpoint(tmp_path / "r"), cfg)
    obs = np.random.default_rng(0).normal(size=(64, 4)).astype(np.float32)
    np.testing.assert_array_equal(act_mem(obs, True), act_disk(obs, True))
    assert set(np.unique(act_mem(obs, True))) <= {0, 1}


class NaNAfter(gym.Env):
    """CartPole-shaped observations; the reward turns NaN after 600 steps of this env."""

    def __init__(self, render_mode=None):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self.count = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self.count += 1
        self.t += 1
        r = float("nan") if self.count > 600 else 1.0
        return np.zeros(2, np.float32), r, self.t >= 10, False, {}


gym.register("bellmanrl-test/PGNaNAfter-v0", entry_point=NaNAfter)


def test_nan_loss_stops_the_run_and_keeps_the_last_good_checkpoint(tmp_path):
    cfg = ppo.Config(env_id="bellmanrl-test/PGNaNAfter-v0", total_timesteps=5_000, n_envs=1, n_steps=128,
                     batch_size=64, n_epochs=1)
    messages = []
    run = Run(tmp_path / "r", algo="ppo", config=cfg, checkpoint_every=256, tensorboard=False, echo=messages.append)
    result = ppo.train(cfg, run)
    assert result.steps < 1_000 and "loss became nan" in result.stop_reason
    assert messages and "nan" in messages[0]
    state = load_checkpoint(tmp_path / "r")
    assert state["step"] <= 600
    assert all(torch.isfinite(v).all() for v in state["model"].values())
