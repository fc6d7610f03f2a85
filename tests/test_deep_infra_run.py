"""Run folders: checkpoint round trip, safe loading, resume == uninterrupted, NaN stop, the CLI."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from bellmanrl.deep import dqn
from bellmanrl.deep.run import Run, load_checkpoint, load_run, read_episodes
from bellmanrl.errors import CheckpointError
from killed_run import train_until_killed

SMALL = dict(env_id="CartPole-v1", total_timesteps=3000, seed=3, learning_starts=500, train_freq=4, gradient_steps=1,
             batch_size=32, hidden=(32,), target_update_interval=200, learning_rate=1e-3, log_interval=250)


def _scalars(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "scalars.jsonl").read_text().splitlines()]


def test_checkpoint_round_trip_restores_network_optimizer_and_counters(tmp_path):
    cfg = dqn.Config(**SMALL)
    res = dqn.train(cfg, Run(tmp_path / "r", algo="dqn", config=cfg, checkpoint_every=1000, tensorboard=False))
    module, config, state = load_run(tmp_path / "r")
    assert module is dqn and config == cfg and state["step"] == 3000
    assert state["log_counts"]["episodes"] == res.episode_returns.size
    for k, v in res.state["model"].items():
        torch.testing.assert_close(state["model"][k], v, rtol=0, atol=0)
    opt_a, opt_b = res.state["optimizer"], state["optimizer"]
    torch.testing.assert_close(opt_a["exp_avg_sq"], opt_b["exp_avg_sq"], rtol=0, atol=0)
    assert opt_a["step"] == opt_b["step"] == res.state["n_updates"]
    assert state["n_updates"] == res.state["n_updates"] > 0
    assert state["rng"]["numpy"]["explore"] == res.state["rng"]["numpy"]["explore"]
    obs = np.random.default_rng(0).normal(size=(16, 4)).astype(np.float32)
    np.testing.assert_array_equal(dqn.make_policy(state, config)(obs, True), dqn.make_policy(res.state, cfg)(obs, True))
    ep = read_episodes(tmp_path / "r")
    np.testing.assert_array_equal(ep["return"], res.episode_returns)


def test_corrupt_foreign_and_unsafe_checkpoints_are_refused(tmp_path):
    good = tmp_path / "good.pt"
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt or not a checkpoint"):
        load_checkpoint(bad)
    torch.save({"model": torch.zeros(2)}, good)
    with pytest.raises(CheckpointError, match="not a bellmanrl checkpoint"):
        load_checkpoint(good)
    torch.save({"format": "bellmanrl-checkpoint", "x": Path("evil")}, good)  # an object pickle needs code
    with pytest.raises(CheckpointError, match="weights-only loading refused"):
        load_checkpoint(good)
    torch.save({"format": "bellmanrl-checkpoint", "algo": "dqn", "config": {}, "step": 1}, good)
    truncated = tmp_path / "cut.pt"
    truncated.write_bytes(good.read_bytes()[:-40])
    with pytest.raises(CheckpointError):
        load_checkpoint(truncated)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing")


def test_resumed_run_equals_uninterrupted_run_in_logged_steps(tmp_path):
    cfg = dqn.Config(**SMALL)
    kw = dict(algo="dqn", config=cfg, checkpoint_every=1000, tensorboard=False)
    dqn.train(cfg, Run(tmp_path / "full", **kw))

    # The same run killed at step ~1700: its checkpoint is at 1000, its logs already run past it.
    train_until_killed(dqn, cfg, Run(tmp_path / "crash", **kw), after_step=1700)
    assert read_episodes(tmp_path / "crash")["step"].max() > 1700

    run, state, module, config = Run.resume(tmp_path / "crash", checkpoint_every=1000, tensorboard=False)
    assert state["step"] == 1000 and config == cfg
    resumed = module.train(config, run, resume_state=state)

    ep_full, ep_res = read_episodes(tmp_path / "full"), read_episodes(tmp_path / "crash")
    rows = (tmp_path / "crash" / "episodes.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[1]) for r in rows] == list(range(1, len(rows) + 1))  # episode numbers: no gap, no repeat
    assert np.all(np.diff(ep_res["step"]) > 0) and ep_res["step"].max() <= 3000
    before = ep_full["step"] <= 1000  # identical up to the checkpoint (same seed)
    np.testing.assert_array_equal(ep_res["return"][: before.sum()], ep_full["return"][before])
    assert ep_res["step"][before.sum()] > 1000
    # training statistics: exactly the same logged steps as the uninterrupted run
    assert [r["step"] for r in _scalars(tmp_path / "crash")] == [r["step"] for r in _scalars(tmp_path / "full")] \
        == list(range(250, 3001, 250))
    assert resumed.steps == 3000 and resumed.episode_returns.size == len(rows)
    assert load_checkpoint(tmp_path / "crash")["step"] == 3000


class _NaNAfter(gym.Wrapper):
    def __init__(self, env, after):
        super().__init__(env)
        self.t, self.after = 0, after

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.t += 1
        return obs, (float("nan") if self.t > self.after else r), term, trunc, info


def test_nan_loss_stops_the_run_and_keeps_the_last_good_checkpoint(tmp_path):
    cfg = dqn.Config(**{**SMALL, "total_timesteps": 2000})
    messages = []
    run = Run(tmp_path / "nan", algo="dqn", config=cfg, checkpoint_every=500, tensorboard=False, echo=messages.append)
    res = dqn.train(cfg, run, env_fn=lambda: _NaNAfter(gym.make("CartPole-v1"), 1100))
    assert res.stop_reason.startswith("loss became nan") and res.steps < 2000
    assert len(messages) == 1 and "last good checkpoint kept" in messages[0]
    state = load_checkpoint(tmp_path / "nan")
    assert state["step"] == 1000
    assert all(torch.isfinite(v).all() for v in state["model"].values())


def _cli(*args, cwd):
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    return subprocess.run([sys.executable, "-m", "bellmanrl.cli.main", *args], cwd=cwd, capture_output=True,
                          text=True, env=env, timeout=300)


def test_cli_train_evaluate_plot_resume_and_one_line_errors(tmp_path, capsys):
    from bellmanrl.cli.main import main

    run_dir = tmp_path / "run"
    # end to end in a subprocess: the installed entry point, JSON summary, files in the run folder
    p = _cli("train", "dqn", "--env", "CartPole-v1", "--timesteps", "800", "--set", "learning_starts=200",
             "--set", "hidden=[16]", "--set", "train_freq=4", "--set", "gradient_steps=1", "--seed", "2",
             "--run-dir", str(run_dir), "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["steps"] == 800 and summary["episodes"] > 5 and summary["algo"] == "dqn"
    assert (run_dir / "config.toml").is_file() and any((run_dir / "tb").iterdir())
    # the other commands in-process (same parser and error handling, without paying torch's import again)
    assert main(["train", "--resume", str(run_dir), "--timesteps", "1000", "--json", "--no-tensorboard"]) == 0
    assert json.loads(capsys.readouterr().out)["steps"] == 1000
    assert main(["evaluate", str(run_dir), "--episodes", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["returns"]) == 3 and out["mean"] == pytest.approx(np.mean(out["returns"]))
    assert out["ci95"][0] <= out["mean"] <= out["ci95"][1] and out["std"] == pytest.approx(np.std(out["returns"]))
    assert main(["plot", str(run_dir), str(run_dir), "--out", str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").stat().st_size > 1000
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "checkpoint.pt").write_bytes(b"garbage")
    capsys.readouterr()
    for args, needle in [(("evaluate", str(tmp_path / "broken")), "corrupt"),
                         (("train", "dqn", "--env", "NoSuchEnv-v9"), "unknown environment id 'NoSuchEnv-v9'"),
                         (("train", "dqn", "--env", "Pendulum-v1", "--run-dir", str(tmp_path / "p")), "discrete actions"),
                         (("train", "--resume", str(run_dir), "--seed", "3"), "drop --seed")]:
        assert main(list(args)) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1 and err.startswith("bellmanrl: error:"), err
    assert not (tmp_path / "p").exists()  # a config error writes no run folder


def test_tour_section_trains_writes_its_figure_and_run_folders(tmp_path):
    from bellmanrl.tour.deep import section
    from bellmanrl.tour import SECTIONS, TourContext

    assert "bellmanrl.tour.deep:section" in SECTIONS
    sec = section(TourContext(run_dir=tmp_path, seed=0, quick=True))
    assert sec.figures and all(f.is_file() and f.stat().st_size > 1000 for f in sec.figures)
    assert "DQN" in sec.text and "1000 steps" in sec.text
    ep = read_episodes(tmp_path / "deep-dqn-cartpole")
    assert ep["step"].size > 0 and ep["step"].max() <= 1000
    assert load_checkpoint(tmp_path / "deep-dqn-cartpole")["step"] == 1000
    assert (tmp_path / "deep_target_network.png").is_file() and "no target network: mean max-Q" in sec.text


def test_save_replay_puts_the_buffer_in_the_checkpoint_and_resume_reads_it(tmp_path):
    cfg = dqn.Config(**{**SMALL, "total_timesteps": 800, "buffer_size": 600})
    dqn.train(cfg, Run(tmp_path / "r", algo="dqn", config=cfg, tensorboard=False, save_replay=True))
    state = load_checkpoint(tmp_path / "r")
    rep = state["replay"]
    assert rep["size"] == 600 and rep["pos"] == 800 % 600 and rep["obs"].shape == (600, 4)
    # stored discounts are gamma (continue or truncate) or 0 (terminated), nothing else
    assert torch.isfinite(rep["next_obs"]).all() and set(np.unique(rep["discounts"].numpy())) <= {0.0, np.float32(0.99)}
    run, state, module, config = Run.resume(tmp_path / "r", tensorboard=False, save_replay=True)
    res = module.train(dataclasses.replace(config, total_timesteps=1000), run, resume_state=state)
    assert res.steps == 1000 and load_checkpoint(tmp_path / "r")["replay"]["size"] == 600
