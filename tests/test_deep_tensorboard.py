"""TensorBoard event files: Stable-Baselines3's tag names, and no step twice after a resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bellmanrl.deep import dqn, ppo
from bellmanrl.deep import policy_gradient_math as pgm
from bellmanrl.deep.run import Run, read_episodes, tensorboard_tag
from killed_run import train_until_killed

pytest.importorskip("tensorboard", reason="the optional TensorBoard package is not installed")
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

DQN_SMALL = dict(env_id="CartPole-v1", total_timesteps=3000, seed=3, learning_starts=500, train_freq=4, gradient_steps=1,
                 batch_size=32, hidden=(32,), target_update_interval=200, learning_rate=1e-3, log_interval=250)


def _scalars(path: Path) -> dict[str, list[int]]:
    """Every scalar tag of a folder (or one event file) and the steps a reader sees for it."""
    ea = EventAccumulator(str(path), size_guidance={"scalars": 0})
    ea.Reload()
    return {tag: [e.step for e in ea.Scalars(tag)] for tag in ea.Tags()["scalars"]}


def test_explained_variance_by_hand():
    # returns 1, 2, 4 (variance 14/9) and errors 0, 0, 1 (variance 2/9): 1 - 2/14 = 6/7
    assert pgm.explained_variance(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 4.0])) == pytest.approx(6 / 7)
    assert pgm.explained_variance([1.0, 2.0, 4.0], [1.0, 2.0, 4.0]) == 1.0
    assert pgm.explained_variance([0.0, 0.0, 0.0], [1.0, 2.0, 4.0]) == pytest.approx(0.0)  # a constant predicts nothing
    assert np.isnan(pgm.explained_variance([1.0, 2.0], [3.0, 3.0]))
    torch = pytest.importorskip("torch")
    assert pgm.explained_variance(torch.tensor([[1.0], [2.0], [3.0]]), np.array([1.0, 2.0, 4.0])) == pytest.approx(6 / 7)


def test_tags_follow_stable_baselines3():
    assert tensorboard_tag("loss") == "train/loss"
    assert tensorboard_tag("exploration_rate") == "rollout/exploration_rate"
    assert tensorboard_tag("rollout/ep_rew_mean") == "rollout/ep_rew_mean"


def test_ppo_and_dqn_write_the_tags_sb3_dashboards_read(tmp_path):
    cfg = ppo.Config(env_id="CartPole-v1", total_timesteps=1024, n_steps=128, n_envs=2, batch_size=64, n_epochs=2,
                     hidden=(16,), seed=0)
    ppo.train(cfg, Run(tmp_path / "ppo", algo="ppo", config=cfg))
    tags = _scalars(tmp_path / "ppo" / "tb")
    sb3_ppo = {"rollout/ep_rew_mean", "rollout/ep_len_mean", "time/fps", "train/loss", "train/entropy_loss",
               "train/policy_gradient_loss", "train/value_loss", "train/explained_variance", "train/approx_kl",
               "train/clip_fraction", "train/clip_range", "train/learning_rate", "train/n_updates"}
    assert sb3_ppo <= set(tags), sorted(sb3_ppo - set(tags))
    assert {"episode/return", "episode/length"} <= set(tags)  # bellmanrl's per-episode tags beside them
    assert tags["train/loss"] == list(range(256, 1025, 256))  # one row per rollout, at its env step
    assert "train/std" not in tags  # a categorical policy has no standard deviation

    cfg = ppo.Config(env_id="Pendulum-v1", total_timesteps=256, n_steps=64, n_envs=2, batch_size=64, n_epochs=1,
                     hidden=(16,), seed=0)
    ppo.train(cfg, Run(tmp_path / "pendulum", algo="ppo", config=cfg))
    assert "train/std" in _scalars(tmp_path / "pendulum" / "tb")  # SB3's, for Gaussian policies

    cfg = dqn.Config(**{**DQN_SMALL, "total_timesteps": 1000})
    dqn.train(cfg, Run(tmp_path / "dqn", algo="dqn", config=cfg))
    tags = _scalars(tmp_path / "dqn" / "tb")
    sb3_dqn = {"rollout/ep_rew_mean", "rollout/ep_len_mean", "rollout/exploration_rate", "time/fps", "train/loss",
               "train/learning_rate", "train/n_updates"}
    assert sb3_dqn <= set(tags), sorted(sb3_dqn - set(tags))
    assert "train/q_mean" in tags and "train/epsilon" not in tags


def test_after_kill_and_resume_readers_see_each_step_once(tmp_path):
    cfg = dqn.Config(**DQN_SMALL)  # killed at ~1700 steps, its checkpoint at 1000
    train_until_killed(dqn, cfg, Run(tmp_path / "r", algo="dqn", config=cfg, checkpoint_every=1000), after_step=1700)
    (first,) = list((tmp_path / "r" / "tb").iterdir())
    before = _scalars(first)
    assert max(before["train/loss"]) == 1500 and max(before["episode/return"]) > 1700  # events past the checkpoint

    resumed, state, module, config = Run.resume(tmp_path / "r", checkpoint_every=1000)
    assert state["step"] == 1000
    module.train(config, resumed, resume_state=state)
    assert len(list((tmp_path / "r" / "tb").iterdir())) == 2
    after = _scalars(tmp_path / "r" / "tb")
    for tag, steps in after.items():
        assert len(steps) == len(set(steps)), f"{tag} has repeated steps"
        assert steps == sorted(steps), tag
    assert after["train/loss"] == list(range(750, 3001, 250))  # learning starts at 500: the first loss row is at 750
    assert after["rollout/exploration_rate"] == list(range(250, 3001, 250))
    # the episodes a reader sees are exactly the ones episodes.csv kept: the killed segment's are gone
    kept = read_episodes(tmp_path / "r")["step"].tolist()
    assert after["episode/return"] == after["episode/length"] == sorted(set(kept))
