"""DQN's options beside the lecture's story: no target network, the exponential epsilon schedule.

* ``target_update_interval = 0``: the online network is its own target. The checkpoint holds no
  target; the written-out step and autograd agree on it step for step (so each update's target
  comes from the weights the previous update left); and it is not the frozen-target run.
* ``exploration_schedule = "exponential"``: epsilon = max(floor, start decay^episodes) by hand,
  and the logged epsilon follows the number of finished episodes.
* ``LunarLander-v2`` (the lecture's exercise) trains through the CLI as LunarLander-v3 with a note.
* Random actions for one environment drawn as scalars are NumPy's sized draws, number for number.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from bellmanrl.deep import dqn
from bellmanrl.deep.run import Run
from bellmanrl.deep.value_targets import exponential_schedule
from bellmanrl.errors import ConfigError

BASE = dict(env_id="CartPole-v1", total_timesteps=300, learning_starts=200, train_freq=100, gradient_steps=16,
            batch_size=32, hidden=(32, 32), learning_rate=1e-3, seed=3)


def test_no_target_network_moves_its_target_every_step_on_both_paths():
    fast = dqn.train(dqn.Config(**BASE, target_update_interval=0))
    slow = dqn.train(dqn.Config(**BASE, target_update_interval=0, hand_gradients=False))
    frozen = dqn.train(dqn.Config(**BASE, target_update_interval=10_000))
    assert "target" not in fast.state and "target" in frozen.state
    assert fast.state["n_updates"] == slow.state["n_updates"] == 16
    for k, v in fast.state["model"].items():
        torch.testing.assert_close(v, slow.state["model"][k], rtol=1e-4, atol=1e-5)
    assert any(not torch.allclose(v, frozen.state["model"][k]) for k, v in fast.state["model"].items())


def test_exponential_schedule_by_hand_and_in_the_log():
    assert exponential_schedule(1.0, 0.5, 0.1, 0) == 1.0
    assert exponential_schedule(1.0, 0.5, 0.1, 2) == 0.25
    assert exponential_schedule(1.0, 0.5, 0.1, 10) == 0.1  # the floor
    cfg = dqn.Config(env_id="CartPole-v1", total_timesteps=1200, learning_starts=100, train_freq=4, gradient_steps=1,
                     batch_size=16, hidden=(16,), exploration_schedule="exponential", epsilon_decay=0.9,
                     exploration_final_eps=0.2, log_interval=200, seed=0)
    run = Run(None, algo="dqn", config=cfg)
    res = dqn.train(cfg, run)
    for row in run.scalars:
        episodes = int((res.episode_steps <= row["step"]).sum())
        # the row at step s is written after the vector step that reached s: episodes ended by then count
        assert row["exploration_rate"] == pytest.approx(max(0.2, 0.9 ** episodes), rel=1e-6)
    assert run.scalars[-1]["exploration_rate"] == pytest.approx(0.2)
    assert res.state["episodes"] == res.episode_returns.size
    with pytest.raises(ConfigError, match="exploration_schedule must be one of linear, exponential"):
        dqn.Config(exploration_schedule="cosine")
    with pytest.raises(ConfigError, match="epsilon_decay must lie in"):
        dqn.Config(epsilon_decay=1.5)
    with pytest.raises(ConfigError, match="target_update_interval must be >= 0"):
        dqn.Config(target_update_interval=-1)


def test_lunarlander_v2_trains_as_v3_through_the_cli(tmp_path, capsys):
    pytest.importorskip("Box2D", reason="LunarLander needs the box2d extra")
    from bellmanrl.cli.main import main

    run_dir = tmp_path / "ll"
    with pytest.warns(Warning, match="LunarLander-v2 was removed from Gymnasium; using LunarLander-v3"):
        assert main(["train", "dqn", "--env", "LunarLander-v2", "--timesteps", "300", "--set", "learning_starts=100",
                     "--set", "hidden=[16]", "--set", "gradient_steps=1", "--run-dir", str(run_dir), "--json",
                     "--no-tensorboard", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == 300 and summary["env_id"] == "LunarLander-v3"
    assert np.isfinite(summary["mean_return_last_20"])
    assert 'env_id = "LunarLander-v3"' in (run_dir / "config.toml").read_text()


@pytest.mark.parametrize("n_envs", [1, 3])
@pytest.mark.parametrize("n_actions", [2, 4, 18])
def test_uniform_actions_are_numpys_sized_draw_number_for_number(n_actions, n_envs):
    from bellmanrl.deep.q_loop import uniform_actions

    ours, numpys = np.random.default_rng(11), np.random.default_rng(11)
    for _ in range(500):
        a = uniform_actions(ours, n_actions, n_envs)
        b = numpys.integers(0, n_actions, size=n_envs)
        assert a.dtype == b.dtype and a.shape == (n_envs,)
        np.testing.assert_array_equal(a, b)
    assert ours.random() == numpys.random()  # the same state afterwards: later draws agree too
