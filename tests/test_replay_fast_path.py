"""The one-environment replay path of the value-based learners stores what the general one stores.

:meth:`ReplayBuffer.add_frame_step` (one compiled call) against :meth:`FrameStore.advance` plus
:meth:`ReplayBuffer.add` on hand-made stacks (shifts and not, episode starts, both rings
wrapping, frames overwritten, clipped rewards and terminal steps); :func:`step_one_into_replay`
against :func:`step_into_replay` on a fake game with lives; and a DQN run on Breakout, saved and
resumed, whose replay, episodes and network end equal to the general path's (slow).
"""

from __future__ import annotations

import dataclasses
import importlib.util

import gymnasium as gym
import numpy as np
import pytest
import torch

from bellmanrl.deep.envs import EpisodeStats, SameStepVectorEnv
from bellmanrl.deep.replay import (FrameStore, PrioritizedReplayBuffer, ReplayBuffer, step_into_replay,
                                   step_one_into_replay)
from bellmanrl.envs.atari import AtariLives, learning_signal


def _buffers(capacity, frame_shape, prioritized=False, n_frames=None):
    """Two equal empty buffers with their frames stored once (the store shrunk to ``n_frames``)."""
    out = []
    for _ in range(2):
        kind = PrioritizedReplayBuffer if prioritized else ReplayBuffer
        buf = kind(capacity, (4, *frame_shape), np.random.default_rng(0), obs_dtype=np.uint8, frame_envs=1)
        if n_frames is not None:
            buf.frames = FrameStore(n_frames, frame_shape, 1, 4)
        out.append(buf)
    return out


def _general_add(buf, stack, action, reward, terminal, gamma, lives=True):
    """What :func:`step_into_replay` does with one env's transition, its learning signal included."""
    store = buf.frames
    obs = store.cur.copy()
    nxt = store.advance(stack[None])
    r, term = learning_signal(np.array([reward]), np.array([terminal]), np.zeros(1, bool) if lives else None)
    buf.add(obs, np.array([action]), r, np.float32(gamma) * np.logical_not(term), nxt)


def _assert_same(a, b):
    for name in ("obs", "next_obs", "actions", "rewards", "discounts"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.tobytes() == y.tobytes(), name  # bytes: a -0.0 reward would differ from 0.0
    assert (a.pos, a.size) == (b.pos, b.size)
    fa, fb = a.frames, b.frames
    assert fa.pushed == fb.pushed and fa.frames.tobytes() == fb.frames.tobytes()
    np.testing.assert_array_equal(fa.cur, fb.cur)
    if isinstance(a, PrioritizedReplayBuffer):
        np.testing.assert_array_equal(a.tree, b.tree)


def _stacks(rng, n, frame_shape, p_new=0.15, p_end=0.05):
    """``n`` steps of ``(stack, reward, terminal, start)``: mostly shifts by one fresh frame, some
    stacks that are not a shift, episode ends (then ``start``, the next episode's first stack,
    padded with its reset frame or not)."""
    stack = rng.integers(0, 4, (4, *frame_shape), dtype=np.uint8)  # few values: repeated frames happen
    steps = []
    for _ in range(n):
        if rng.random() < p_new:
            stack = rng.integers(0, 4, (4, *frame_shape), dtype=np.uint8)
        else:
            stack = np.concatenate([stack[1:], rng.integers(0, 4, (1, *frame_shape), dtype=np.uint8)])
        reward = float(rng.choice([0.0, -0.0, 1.0, 4.0, -2.5, 0.5]))
        start = None
        if rng.random() < p_end:
            first = rng.integers(0, 4, frame_shape, dtype=np.uint8)
            start = np.stack([first] * 4) if rng.random() < 0.5 else rng.integers(0, 4, (4, *frame_shape),
                                                                                  dtype=np.uint8)
        steps.append((stack, reward, bool(rng.random() < 0.2), start))
        if start is not None:
            stack = start
    return steps


@pytest.mark.parametrize("frame_shape", [(6, 6), (4, 8)])  # 36 bytes a frame (compared as bytes), 32 (as words)
@pytest.mark.parametrize("capacity, n_frames", [(50, None), (7, None), (30, 5), (30, 3)])
@pytest.mark.parametrize("prioritized", [False, True])
def test_the_compiled_step_stores_what_advance_and_add_store(frame_shape, capacity, n_frames, prioritized):
    """300 steps through replays of 50 and 7 transitions (both rings wrap) and through frame stores
    of 5 and 3 frames, fewer than a stack: the shift check then reads overwritten frames."""
    rng = np.random.default_rng(1)
    fast, general = _buffers(capacity, frame_shape, prioritized, n_frames)
    first = rng.integers(0, 4, (1, 4, *frame_shape), dtype=np.uint8)
    fast.frames.start(np.arange(1), first)
    general.frames.start(np.arange(1), first)
    shifts = 0
    for i, (stack, reward, terminal, start) in enumerate(_stacks(rng, 300, frame_shape)):
        before = fast.frames.pushed
        slot = fast.add_frame_step(stack, i % 3, reward, True, terminal, np.float32(0.9))
        _general_add(general, stack, i % 3, reward, terminal, 0.9)
        assert slot == (general.pos - 1) % capacity
        shifts += fast.frames.pushed - before == 1
        if start is not None:
            fast.frames.start(np.arange(1), start[None])
            general.frames.start(np.arange(1), start[None])
        _assert_same(fast, general)
    assert 150 < shifts < 300  # both branches ran
    if n_frames is None:  # the stacks read back (with a store of fewer frames than a stack they cannot)
        o_f, _, _, _, n_f = fast.take(np.arange(len(fast)))
        o_g, _, _, _, n_g = general.take(np.arange(len(general)))
        np.testing.assert_array_equal(o_f, o_g)
        np.testing.assert_array_equal(n_f, n_g)


def test_rewards_are_stored_unclipped_without_lives_and_a_nan_stays_nan():
    fast, general = _buffers(10, (4, 8))
    stack = np.zeros((4, 4, 8), dtype=np.uint8)
    for buf in (fast, general):
        buf.frames.start(np.arange(1), stack[None])
    for reward in (4.0, -2.5, float("nan"), -0.0):
        fast.add_frame_step(stack, 0, reward, False, False, np.float32(0.5))
        _general_add(general, stack, 0, reward, False, 0.5, lives=False)
    _assert_same(fast, general)
    np.testing.assert_array_equal(fast.rewards[:4], [4.0, -2.5, np.nan, 0.0])
    clipped = ReplayBuffer(10, (4, 4, 8), np.random.default_rng(0), obs_dtype=np.uint8, frame_envs=1)
    clipped.frames.start(np.arange(1), stack[None])
    for reward in (4.0, -2.5, float("nan"), -0.0):
        clipped.add_frame_step(stack, 0, reward, True, True, np.float32(0.5))
    assert clipped.rewards[:4].tobytes() == np.sign(np.array([4.0, -2.5, np.nan, -0.0], np.float32)).tobytes()
    np.testing.assert_array_equal(clipped.discounts[:4], 0.0)


# --------------------------------------------------------------------------- through a vector env


class Game(gym.Env):
    """A 6x6 game of ``length`` steps (cut short, truncated, every third episode), a life lost
    every fifth step, rewards -3, 0 and 2 in turn, frames from a seeded generator."""

    observation_space = gym.spaces.Box(0, 255, (6, 6), np.uint8)
    action_space = gym.spaces.Discrete(3)

    def __init__(self, length=23):
        self.length, self.episode = length, 0

    def get_action_meanings(self):
        return ["NOOP", "FIRE", "LEFT"]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode += 1
        self.t, self.lives = 0, 9
        return self._frame(), {"lives": self.lives}

    def _frame(self):
        return self.np_random.integers(0, 3, (6, 6), dtype=np.uint8)

    def step(self, action):
        self.t += 1
        if self.t % 5 == 0:
            self.lives -= 1
        end = self.t >= self.length - 7 * (self.episode % 3 == 0)
        cut = end and self.episode % 3 == 0
        return self._frame(), [-3.0, 0.0, 2.0][self.t % 3], end and not cut, cut, {"lives": self.lives}


def _vec(lives=True):
    env = AtariLives(Game()) if lives else Game()
    envs = SameStepVectorEnv([lambda: gym.wrappers.FrameStackObservation(env, 4)])
    obs, _ = envs.reset(seed=3)
    return envs, obs


@pytest.mark.parametrize("lives", [True, False])
@pytest.mark.parametrize("prioritized", [False, True])
@pytest.mark.parametrize("copy", [True, False])
def test_the_one_env_step_stores_and_returns_what_the_vector_step_does(lives, prioritized, copy):
    """200 steps (episodes that end and are cut, lost lives; replay of 64 wrapping), same actions;
    with ``copy`` False the observations are the environment's own arrays, as in ``ReplayLoop``."""
    fast, general = _buffers(64, (6, 6), prioritized)
    envs_f, obs_f = _vec(lives)
    envs_g, obs_g = _vec(lives)
    envs_f.copy = copy
    stats_f, stats_g = EpisodeStats(1), EpisodeStats(1)
    ended_f, ended_g = [], []
    actions = np.random.default_rng(2).integers(0, 3, 200)
    for a in actions:
        obs_f, r_f, done_f = step_one_into_replay(envs_f, obs_f, a, fast, np.float32(0.9))
        obs_g, r_g, done_g = step_into_replay(envs_g, obs_g, np.array([a]), general, None, np.float32(0.9), np.uint8)
        np.testing.assert_array_equal(obs_f, obs_g)
        assert obs_f.shape == (1, 4, 6, 6) and obs_f.dtype == np.uint8
        assert (obs_f.base is None) == copy  # a fresh array, or a view of the environment's own
        assert (r_f, done_f) == (r_g[0], done_g[0])
        ended_f += stats_f.update_one(r_f, done_f)
        ended_g += stats_g.update(r_g, done_g)
        _assert_same(fast, general)
    assert ended_f == ended_g and len(ended_f) >= 8
    assert (fast.discounts[:64] == 0).any() and (fast.rewards[:64] < 0).any()


def test_one_env_scalar_episode_stats_match_the_array_ones():
    rng = np.random.default_rng(0)
    one, many = EpisodeStats(1), EpisodeStats(1)
    for _ in range(100):
        r, done = float(rng.normal()), bool(rng.random() < 0.1)
        assert list(one.update_one(r, done)) == many.update(np.array([r]), np.array([done]))
        assert one.returns[0] == many.returns[0] and one.lengths[0] == many.lengths[0]


# --------------------------------------------------------------------------- a DQN run on Breakout


needs_ale = pytest.mark.skipif(importlib.util.find_spec("ale_py") is None,
                               reason="ale-py is not installed (the atari extra)")


@needs_ale
@pytest.mark.slow
def test_dqn_on_breakout_saves_resumes_and_ends_as_on_the_general_path(monkeypatch, tmp_path):
    """The zoo preset for 1100 steps, learning from step 1000, a replay of 1200 saved in the
    checkpoint, then resumed to 1500 (it wraps; 125 gradient steps in all): the same episodes,
    checkpoints, replay, frames, random streams and network on both paths."""
    from bellmanrl.deep import dqn, q_loop
    from bellmanrl.deep.registry import resolve_config
    from bellmanrl.deep.run import Run

    _, zoo = resolve_config("dqn", "ALE/Breakout-v5", preset="zoo")
    cfg = dataclasses.replace(zoo, total_timesteps=1100, learning_starts=1000, buffer_size=1200, batch_size=32,
                              torch_threads=1, seed=5)
    init = q_loop.ReplayLoop.__init__
    paths = []

    def general_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        paths.append(self.one_env_frames)
        self.one_env_frames, self.envs.copy = False, True

    def run_both_legs(name):
        first = dqn.train(cfg, Run(tmp_path / name, algo="dqn", config=cfg, tensorboard=False, save_replay=True))
        run, state, _, config = Run.resume(tmp_path / name, tensorboard=False, save_replay=True)
        run.config = config = dataclasses.replace(config, total_timesteps=1500)
        return first, dqn.train(config, run, resume_state=state)

    fast = run_both_legs("fast")
    monkeypatch.setattr(q_loop.ReplayLoop, "__init__", general_init)
    general = run_both_legs("general")
    assert paths == [True, True]  # both legs of the second run were forced off the one-env path
    for f, g in zip(fast, general):
        np.testing.assert_array_equal(f.episode_returns, g.episode_returns)
        np.testing.assert_array_equal(f.episode_lengths, g.episode_lengths)
        for key in ("obs", "next_obs", "actions", "rewards", "discounts", "pos", "size"):
            a, b = f.state["replay"][key], g.state["replay"][key]
            assert torch.equal(a, b) if torch.is_tensor(a) else a == b, key
        assert torch.equal(f.state["replay"]["frames"]["frames"], g.state["replay"]["frames"]["frames"])
        for key, value in f.state["model"].items():
            assert torch.equal(value, g.state["model"][key]), key
        assert f.state["rng"]["numpy"] == g.state["rng"]["numpy"]  # the same draws, in the same order
        assert torch.equal(f.state["rng"]["torch"], g.state["rng"]["torch"])
        assert f.state["n_updates"] == g.state["n_updates"]
    assert len(fast[1].episode_returns) >= 3 and fast[1].state["n_updates"] > 100
    assert fast[1].state["replay"]["size"] == 1200  # the replay wrapped
