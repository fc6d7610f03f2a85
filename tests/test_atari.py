"""Atari: the learning signal, frames stored once in replay, the pipeline's wrappers, presets, a smoke run.

The frame store and the learning signal are checked on hand-made environments (fast, no ale-py);
the wrapper order, shapes, dtypes and life handling on real ALE games (skipped where ale-py is
not installed); one slow end-to-end run trains DQN on Pong through the CLI and records it.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch

from bellmanrl.deep.envs import EpisodeStats, SameStepVectorEnv, make_env
from bellmanrl.deep.replay import NStepWindows, PrioritizedReplayBuffer, ReplayBuffer, replay_bytes, step_into_replay
from bellmanrl.envs.atari import AtariLives, learning_signal
from bellmanrl.errors import ResourceLimitError, UnknownEnvironmentError


# --------------------------------------------------------------------------- the learning signal


def test_learning_signal_clips_rewards_and_ends_the_bootstrap_at_a_lost_life():
    r = np.array([7.0, -3.0, 0.0, 1.0])
    term = np.array([False, False, True, False])
    lost = np.array([True, False, False, False])
    r_learn, term_learn = learning_signal(r, term, lost)
    np.testing.assert_array_equal(r_learn, [1.0, -1.0, 0.0, 1.0])
    np.testing.assert_array_equal(term_learn, [True, False, True, False])
    same_r, same_t = learning_signal(r, term, None)  # not an Atari pipeline: unchanged
    assert same_r is r and same_t is term


class FakeGame(gym.Env):
    """An ALE-like game: frames count the steps, rewards of 7, a life lost every 3rd step, FIRE logged.

    ``frame_t`` is a 6x6 uint8 image filled with a number unique to the step (over all
    instances, through ``base``), so a stack rebuilt from the wrong frames is seen at once.
    Episodes end (terminated) after ``lengths[k]`` steps, or are truncated where ``truncate``.
    """

    metadata = {"render_modes": []}

    def __init__(self, lengths=(9,), truncate=(), base=0):
        self.observation_space = gym.spaces.Box(0, 255, (6, 6), np.uint8)
        self.action_space = gym.spaces.Discrete(2)
        self.lengths, self.truncate, self.counter = list(lengths), set(truncate), base
        self.episode, self.t, self.actions = -1, 0, []

    def get_action_meanings(self):
        return ["NOOP", "FIRE"]

    def _frame(self):
        self.counter = (self.counter + 1) % 251
        return np.full((6, 6), self.counter, dtype=np.uint8)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode += 1
        self.t, self.lives = 0, 3
        return self._frame(), {"lives": self.lives}

    def step(self, action):
        self.actions.append(int(action))
        self.t += 1
        if self.t % 3 == 0 and self.lives > 1:
            self.lives -= 1
        n = self.lengths[self.episode % len(self.lengths)]
        end = self.t >= n
        cut = end and self.episode in self.truncate
        return self._frame(), 7.0, end and not cut, cut, {"lives": self.lives}


def fake_vec(n_envs=2, lengths=(9,), truncate=(), lives=True, stack=4):
    def make(i):
        env = FakeGame(lengths, truncate, base=100 * i)
        env = AtariLives(env) if lives else env
        return gym.wrappers.FrameStackObservation(env, stack)

    envs = SameStepVectorEnv([lambda i=i: make(i) for i in range(n_envs)])
    obs, _ = envs.reset(seed=0)
    return envs, obs


def test_atari_lives_marks_lost_lives_and_presses_fire_after_reset_and_each_lost_life():
    envs, _ = fake_vec(n_envs=1, lengths=(9,))
    game = envs.envs[0].unwrapped
    assert game.actions == [1]  # FIRE on reset
    flags = []
    for _ in range(3):
        envs.step(np.array([0]))
        flags.append(bool(envs.life_lost[0]))
    # the 2nd agent step is the game's 3rd (FIRE was the 1st): a life is lost, then FIRE pressed
    assert flags == [False, True, False]
    assert game.actions == [1, 0, 0, 1, 0]


def test_rewards_are_clipped_and_lost_lives_terminal_for_learning_but_not_in_the_log():
    envs, obs = fake_vec(n_envs=1, lengths=(30,))
    buf = ReplayBuffer(100, (4, 6, 6), np.random.default_rng(0), obs_dtype=np.uint8, frame_envs=1)
    stats = EpisodeStats(1)
    returned, ends, lost = [], [], []
    for _ in range(12):
        obs, r, done = step_into_replay(envs, obs, np.array([0]), buf, None, 0.9, np.uint8)
        returned.append(float(r[0]))
        ends.append(bool(done[0]))
        lost.append(bool(envs.life_lost[0]))
        stats.update(r, done)
    _, _, r_stored, d_stored, _ = buf.take(np.arange(len(buf)))
    assert all(x > 7.0 - 1e-9 for x in returned)  # the log sees the game's rewards (7, or 14 with a FIRE)
    np.testing.assert_array_equal(r_stored, 1.0)  # the learner sees their sign
    assert any(lost) and not any(ends)  # a lost life does not end the game ...
    np.testing.assert_allclose(d_stored, np.where(lost, 0.0, 0.9))  # ... but ends the bootstrap
    assert stats.returns[0] == pytest.approx(sum(returned))


def test_a_lost_life_closes_the_n_step_windows():
    envs, obs = fake_vec(n_envs=1, lengths=(40,))
    buf = ReplayBuffer(100, (4, 6, 6), np.random.default_rng(0), obs_dtype=np.uint8, frame_envs=1)
    windows = NStepWindows(1, 3, 0.5)
    lost = []
    for _ in range(5):
        obs, _, _ = step_into_replay(envs, obs, np.array([0]), buf, windows, 0.5, np.uint8)
        lost.append(bool(envs.life_lost[0]))
    assert lost == [False, True, False, True, False]
    _, _, g, d, _ = buf.take(np.arange(len(buf)))
    # the life lost at step 2 closes steps 1-2 with discount 0: G = 1 + 0.5 * 1 and G = 1
    np.testing.assert_allclose(g[:2], [1.5, 1.0])
    np.testing.assert_allclose(d[:2], [0.0, 0.0])


# --------------------------------------------------------------------------- frames stored once


def _fill(frame_envs, n_steps, n_envs=2, lengths=(5, 1, 7, 2), truncate=(1, 2), capacity=1000, n_step=1,
          prioritized=False):
    """The same game stream into a buffer storing frames once (``frame_envs``) or whole stacks (``None``)."""
    envs, obs = fake_vec(n_envs, lengths, truncate, lives=False)
    kw = dict(obs_dtype=np.uint8, frame_envs=frame_envs)
    buf = (PrioritizedReplayBuffer(capacity, (4, 6, 6), np.random.default_rng(0), **kw) if prioritized
           else ReplayBuffer(capacity, (4, 6, 6), np.random.default_rng(0), **kw))
    windows = NStepWindows(n_envs, n_step, 0.9) if n_step > 1 else None
    rng = np.random.default_rng(1)
    for _ in range(n_steps):
        obs, _, _ = step_into_replay(envs, obs, rng.integers(0, 2, n_envs), buf, windows, 0.9, np.uint8)
    return buf


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize("n_step", [1, 3])
def test_stacks_rebuilt_from_frames_stored_once_equal_the_stacks_stored_whole(n_step, n_envs):
    # episodes of 5, 1, 7 and 2 steps, the 2nd and 3rd truncated: every kind of boundary; one env
    # (the pointer shift without gathers) and two
    whole = _fill(None, 120 * (3 - n_envs), n_envs=n_envs, n_step=n_step)
    once = _fill(n_envs, 120 * (3 - n_envs), n_envs=n_envs, n_step=n_step)
    assert len(whole) == len(once) > 200
    idx = np.arange(len(whole))
    for a, b in zip(whole.take(idx), once.take(idx)):
        np.testing.assert_array_equal(a, b)
    assert once.frames.pushed < 1.6 * len(once)  # about one frame a transition, not eight


def test_one_envs_live_stacks_equal_the_stacks_stored_whole_after_the_ring_wrapped():
    # a ring of 30 + 3 + 16 + 64 frames, 300 steps: it wraps twice, and the shifted pointers of a
    # stack straddle its end (the gathered, not sliced, comparison)
    whole = _fill(None, 300, n_envs=1, capacity=30)
    once = _fill(1, 300, n_envs=1, capacity=30)
    assert once.frames.pushed > 2 * once.frames.n_frames
    live = np.flatnonzero(~once.dead(np.arange(len(once))))
    assert len(live) > 20
    for a, b in zip(whole.take(live), once.take(live)):
        np.testing.assert_array_equal(a, b)


class NotAShift(gym.Env):
    """Stacks of 4 random 6x6 frames, no frame shared with the last stack: nothing to store once."""

    observation_space = gym.spaces.Box(0, 255, (4, 6, 6), np.uint8)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.np_random.integers(0, 256, (4, 6, 6), dtype=np.uint8), 0.0, False, False, {}


def test_one_envs_stacks_that_are_not_shifts_are_stored_whole_and_rebuilt_exactly():
    bufs = {}
    for frame_envs in (None, 1):
        env = NotAShift()
        env.observation_space.seed(0)
        envs = SameStepVectorEnv([lambda: env])
        obs, _ = envs.reset(seed=0)
        bufs[frame_envs] = buf = ReplayBuffer(50, (4, 6, 6), np.random.default_rng(0), obs_dtype=np.uint8,
                                              frame_envs=frame_envs)
        for _ in range(20):
            obs, _, _ = step_into_replay(envs, obs, np.array([0]), buf, None, 0.9, np.uint8)
    assert bufs[1].frames.pushed == 4 * 21  # every frame of every stack pushed
    idx = np.arange(20)
    for a, b in zip(bufs[None].take(idx), bufs[1].take(idx)):
        np.testing.assert_array_equal(a, b)


def test_a_hand_made_episode_boundary_is_rebuilt_exactly():
    # one env, episodes of 2 steps (the first truncated): frames count 1, 2, 3 | 4, 5, 6 | ...
    envs, obs = fake_vec(n_envs=1, lengths=(2,), truncate=(0,), lives=False, stack=3)
    buf = ReplayBuffer(10, (3, 6, 6), np.random.default_rng(0), obs_dtype=np.uint8, frame_envs=1)
    for _ in range(4):
        obs, _, _ = step_into_replay(envs, obs, np.array([0]), buf, None, 0.9, np.uint8)
    o, _, _, d, o2 = buf.take(np.arange(4))
    firsts = lambda stacks: stacks[:, :, 0, 0].tolist()  # noqa: E731 - the number of each frame
    # the first obs of an episode is padded with its reset frame; a truncation's next obs is the
    # real last one (3), not the next episode's reset frame (4)
    assert firsts(o) == [[1, 1, 1], [1, 1, 2], [4, 4, 4], [4, 4, 5]]
    assert firsts(o2) == [[1, 1, 2], [1, 2, 3], [4, 4, 5], [4, 5, 6]]
    np.testing.assert_allclose(d, [0.9, 0.9, 0.9, 0.0])  # truncated bootstraps, terminated does not


def test_transitions_whose_frames_were_overwritten_are_never_sampled():
    # episodes of 1 step push two frames a transition: the ring (capacity + 1/8 + slack) wraps first
    buf = _fill(1, 400, n_envs=1, lengths=(1,), truncate=(), capacity=100)
    dead = buf.dead(np.arange(len(buf)))
    assert dead.any() and not dead.all()
    idx = buf.sample_indices(64, 20)
    assert not buf.dead(idx).any()
    o, _, _, _, o2 = buf.take(idx)
    assert (o[:, :, 0] == o[:, :, -1]).all()  # a one-step episode's obs: the reset frame four times
    assert (o2[:, :, -1, 0, 0] == (o[:, :, -1, 0, 0].astype(int) + 1) % 251).all()
    per = _fill(1, 400, n_envs=1, lengths=(1,), truncate=(), capacity=100, prioritized=True)
    idx, w = per.sample(256, 0.4)
    assert not per.dead(idx).any() and np.isfinite(w).all()


def test_a_million_atari_transitions_fit_when_frames_are_stored_once(monkeypatch):
    once = replay_bytes(1_000_000, (4, 84, 84), np.uint8, frame_envs=1)
    whole = replay_bytes(1_000_000, (4, 84, 84), np.uint8)
    assert 7.0 * 2**30 < once < 8.0 * 2**30 and whole > 52 * 2**30
    monkeypatch.setenv("BELLMANRL_MEMORY_LIMIT", "1G")
    with pytest.raises(ResourceLimitError, match=r"buffer_size=1000000 \(each frame stored once"):
        ReplayBuffer(1_000_000, (4, 84, 84), np.random.default_rng(0), obs_dtype=np.uint8, frame_envs=1)


def test_frames_survive_a_checkpoint_of_the_replay():
    buf = _fill(2, 60)
    again = ReplayBuffer(1000, (4, 6, 6), np.random.default_rng(0), obs_dtype=np.uint8, frame_envs=2)
    again.load_state_dict(buf.state_dict())
    idx = np.arange(len(buf))
    for a, b in zip(buf.take(idx), again.take(idx)):
        np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------------- the max-pool and shrink of a frame


needs_cv2 = pytest.mark.skipif(importlib.util.find_spec("cv2") is None,
                               reason="opencv-python is not installed (pip install bellmanrl[atari])")


@needs_cv2
@pytest.mark.parametrize("src, dst", [((210, 160), (84, 84)), ((210, 160), (64, 64)), ((250, 160), (84, 84)),
                                      ((210, 160), (42, 84)), ((37, 23), (5, 7))])
def test_the_compiled_shrink_gives_opencvs_inter_area_bytes_and_leaves_the_max_in_the_first_screen(src, dst):
    import cv2

    from bellmanrl.envs.area_resize import AreaShrink

    shrink = AreaShrink(src, dst)
    rng = np.random.default_rng(0)
    out = np.zeros(dst, dtype=np.uint8)
    for i in range(60):
        if i % 3 == 0:  # noise: every rounding case
            a, b = rng.integers(0, 256, (2, *src), dtype=np.uint8)
        elif i % 3 == 1:  # a screen's few flat colours, the second screen blank (a reset)
            a = rng.choice(np.array([0, 74, 142, 200, 255], dtype=np.uint8), src)
            b = np.zeros(src, dtype=np.uint8)
        else:  # one colour, a few pixels of another: sums that fall on .5 and on whole numbers
            a = np.full(src, rng.integers(256), dtype=np.uint8)
            b = a.copy()
            b[rng.integers(src[0], size=9), rng.integers(src[1], size=9)] = rng.integers(256)
        pooled = np.maximum(a, b)
        want = cv2.resize(pooled, dst[::-1], interpolation=cv2.INTER_AREA)
        shrink(a, b, out)
        np.testing.assert_array_equal(out, want)
        np.testing.assert_array_equal(a, pooled)  # the max stays in the first screen


class FakeScreen:
    """An ALE's screen calls: palette indices that change in a few rows a frame, a grayscale palette;
    ``palette_size`` colours in use, so new indices keep appearing; counts the grayscale reads."""

    def __init__(self, height=210, width=160, palette_size=40, seed=0):
        self.rng = np.random.default_rng(seed)
        self.gray_of = self.rng.integers(0, 256, 256).astype(np.uint8)  # not monotonic in the index
        self.colours = self.rng.choice(np.arange(0, 256, 2), palette_size, replace=False).astype(np.uint8)
        self.screen = np.full((height, width), self.colours[0], dtype=np.uint8)
        self.gray_reads = 0

    def getScreenDims(self):
        return self.screen.shape

    def getScreen(self, out):
        out[:] = self.screen

    def getScreenGrayscale(self, out):
        self.gray_reads += 1
        out[:] = self.gray_of[self.screen]

    def next_frame(self, rows=6, colours=None):
        pool = self.colours[:colours] if colours else self.colours
        for y in self.rng.integers(0, self.screen.shape[0], rows):
            self.screen[y, self.rng.integers(0, self.screen.shape[1], 5)] = self.rng.choice(pool)


@pytest.mark.parametrize("width", [160, 84])  # 84: not whole 8-byte words, read whole by the emulator
def test_grayscale_by_changed_rows_equals_the_emulators_grayscale_screen(width):
    from bellmanrl.envs.ale_gray import GrayScreen

    ale = FakeScreen(width=width)
    gray = GrayScreen(ale)
    out = np.zeros(ale.screen.shape, dtype=np.uint8)
    for t in range(300):
        ale.next_frame(colours=5 if t < 100 else None)  # a few colours, then new ones keep coming
        np.testing.assert_array_equal(gray.read(out), ale.gray_of[ale.screen], err_msg=f"frame {t}")
        if t == 99 and width % 8 == 0:
            assert ale.gray_reads <= 5  # the palette learned: screens made by rows and the palette
    if width % 8 == 0:
        assert ale.gray_reads < 100  # a grayscale read only where an index was new
    else:
        assert ale.gray_reads == 300


@needs_cv2
def test_the_compiled_shrink_of_frames_that_change_in_a_few_rows_gives_opencvs_bytes_every_frame():
    # the rows none of whose sources changed are copied from the last frame: a frame that moves a
    # few rows, the other screen alternating as a skip's two screens do, a blank second screen now and then
    import cv2

    from bellmanrl.envs.area_resize import AreaShrink

    shrink = AreaShrink((210, 160), (84, 84))
    rng = np.random.default_rng(1)
    screen = rng.choice(np.array([0, 74, 142, 200], dtype=np.uint8), (210, 160))
    other = screen.copy()
    out = np.zeros((84, 84), dtype=np.uint8)
    for t in range(200):
        for y in rng.integers(0, 210, rng.integers(0, 4)):  # none to three rows change
            screen[y, rng.integers(0, 160, 6)] = rng.integers(256)
        a, b = screen.copy(), (np.zeros_like(other) if t % 17 == 0 else other)
        want = cv2.resize(np.maximum(a, b), (84, 84), interpolation=cv2.INTER_AREA)
        np.testing.assert_array_equal(shrink(a, b, out), want, err_msg=f"frame {t}")
        other = screen.copy()


def test_the_compiled_shrink_refuses_what_opencv_computes_otherwise():
    from bellmanrl.envs.area_resize import AreaShrink, area_tab

    for src, dst in [((210, 160), (420, 84)), ((168, 160), (84, 80))]:  # an enlargement; both scales integers
        with pytest.raises(ValueError, match="general area path"):
            AreaShrink(src, dst)
    # 5 pixels into 2: cells of 2.5, the middle pixel split in halves, weights over the cell width
    tab = area_tab(5, 2)
    assert [(d, s) for d, s, _ in tab] == [(0, 0), (0, 1), (0, 2), (1, 2), (1, 3), (1, 4)]
    assert [w for _, _, w in tab] == [np.float32(w) for w in (0.4, 0.4, 0.2, 0.2, 0.4, 0.4)]


# --------------------------------------------------------------------------- the ALE pipeline


needs_ale = pytest.mark.skipif(importlib.util.find_spec("ale_py") is None,
                               reason="ale-py is not installed (pip install bellmanrl[atari])")


def _chain(env):
    out = []
    while env is not None:
        out.append(env)
        env = getattr(env, "env", None)
    return out


@needs_ale
def test_the_reference_pipeline_is_gymnasiums_wrappers_in_sb3s_order():
    from bellmanrl.envs.atari import make_atari_wrappers

    chain = _chain(make_atari_wrappers("ALE/Pong-v5"))
    names = [type(e).__name__ for e in chain]
    assert names[:3] == ["FrameStackObservation", "AtariLives", "AtariPreprocessing"]
    assert type(chain[-1]).__name__ == "AtariEnv" and chain[-1]._frameskip == 1
    pre = chain[2]
    assert (pre.noop_max, pre.frame_skip, pre.screen_size, pre.terminal_on_life_loss) == (30, 4, (84, 84), False)
    chain[0].close()


def _play_both(env_id, n_steps, seed, **game_kwargs):
    """Step :class:`AtariPipeline` and Gymnasium's wrapper chain with one seed and one action
    sequence; assert every step equal; return what happened (lives lost, game ends, truncations)."""
    from bellmanrl.envs.atari import make_atari, make_atari_wrappers

    fast, ref = make_atari(env_id, **game_kwargs), make_atari_wrappers(env_id, **game_kwargs)
    o_fast, i_fast = fast.reset(seed=seed)
    o_ref, i_ref = ref.reset(seed=seed)
    np.testing.assert_array_equal(o_fast, o_ref)
    assert fast.observation_space == ref.observation_space and i_fast["lives"] == i_ref["lives"]
    actions = np.random.default_rng(seed).integers(0, fast.action_space.n, n_steps)
    seen = {"lost": 0, "terminated": 0, "truncated": 0}
    for t, a in enumerate(actions):
        o_fast, r_fast, te_fast, tr_fast, i_fast = fast.step(a)
        o_ref, r_ref, te_ref, tr_ref, i_ref = ref.step(a)
        assert (o_fast == o_ref).all() and o_fast.dtype == np.uint8, f"observations differ at step {t}"
        assert (r_fast, te_fast, tr_fast) == (r_ref, te_ref, tr_ref), f"step {t}"
        assert (i_fast["lives"], i_fast["life_lost"]) == (i_ref["lives"], i_ref["life_lost"]), f"step {t}"
        seen["lost"] += i_fast["life_lost"]
        seen["terminated"] += te_fast
        seen["truncated"] += tr_fast
        if te_fast or tr_fast:  # a new game: no seed, the games' generators go on in step
            o_fast, _ = fast.reset()
            o_ref, _ = ref.reset()
            np.testing.assert_array_equal(o_fast, o_ref)
    fast.close()
    ref.close()
    return seen


@needs_ale
def test_the_pipeline_equals_gymnasiums_wrapper_chain_through_lost_lives_and_game_overs():
    # Breakout: FIRE after each lost life, sticky actions, 30 no-ops at random, games lost
    seen = _play_both("ALE/Breakout-v5", 700, seed=3)
    assert seen["lost"] >= 5 and seen["terminated"] >= 1


@needs_ale
def test_the_pipeline_equals_gymnasiums_wrapper_chain_where_opencv_shrinks_the_frames():
    # 10x10 frames: both scales integers, OpenCV's averaging path, which the pipeline leaves to cv2
    seen = _play_both("ALE/Breakout-v5", 200, seed=4, screen_size=10)
    assert seen["lost"] >= 1


@needs_ale
def test_the_pipeline_equals_gymnasiums_wrapper_chain_through_truncations():
    # Pong cut at 400 emulator frames (100 agent steps): the frame skip breaks off at a truncation
    seen = _play_both("ALE/Pong-v5", 330, seed=5, max_num_frames_per_episode=401)
    assert seen["truncated"] >= 3 and seen["terminated"] == 0


@needs_ale
def test_the_pipeline_drives_the_emulator_with_uint8_stacks():
    from bellmanrl.envs.atari import AtariPipeline

    env = make_env("ALE/Pong-v5")
    assert isinstance(env, AtariPipeline) and env.unwrapped._frameskip == 1
    assert (env.noop_max, env.frame_skip, env.size) == (30, 4, (84, 84))
    assert env.observation_space.shape == (4, 84, 84) and env.observation_space.dtype == np.uint8
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8
    assert (obs == obs[-1]).all()  # the first stack repeats the reset frame
    obs2, *_ = env.step(0)
    np.testing.assert_array_equal(obs2[:-1], obs[1:])  # a shift by one frame
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "different from the unwrapped version": the pipeline is a wrapper
        check_env(env, skip_render_check=True)  # spaces, seeding determinism, and remade from its spec
    env.close()


@needs_ale
def test_breakout_fires_and_goes_on_across_lost_lives_in_evaluation():
    env = make_env("ALE/Breakout-v5")
    assert env.get_wrapper_attr("fire") == 1  # Breakout needs FIRE; Pong does not care
    env.reset(seed=0)
    lost = False
    for _ in range(2000):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        if info["life_lost"]:
            lost = True
            assert not terminated and info["lives"] >= 1  # the game goes on: no end at a lost life
            break
    assert lost
    env.close()


def test_zoo_presets_exist_for_every_atari_learner():
    from bellmanrl.deep.registry import resolve_config

    _, dqn_cfg = resolve_config("dqn", "ALE/Breakout-v5", preset="zoo")
    assert (dqn_cfg.buffer_size, dqn_cfg.learning_rate, dqn_cfg.learning_starts, dqn_cfg.target_update_interval,
            dqn_cfg.exploration_final_eps) == (100_000, 1e-4, 100_000, 1_000, 0.01)
    _, ppo_cfg = resolve_config("ppo", "ALE/Pong-v5", preset="zoo")
    assert (ppo_cfg.n_envs, ppo_cfg.n_steps, ppo_cfg.batch_size, ppo_cfg.clip_range, ppo_cfg.ent_coef) == (8, 128, 256, 0.1, 0.01)
    _, a2c_cfg = resolve_config("a2c", "ALE/Pong-v5", preset="zoo")
    assert (a2c_cfg.n_envs, a2c_cfg.vf_coef, a2c_cfg.optimizer) == (16, 0.25, "rmsprop")
    _, rb = resolve_config("rainbow", "ALE/Pong-v5", preset="zoo")
    assert rb.noisy and rb.prioritized and rb.n_step == 3 and rb.learning_rate == 6.25e-5
    from bellmanrl.deep.registry import algorithm_names, atari_presets

    have = {algo for algo in algorithm_names() if atari_presets(algo)}
    assert have == {"dqn", "c51", "qrdqn", "rainbow", "ppo", "a2c"}
    for algo in have:  # every field name and type checked by the Config
        resolve_config(algo, "ALE/Pong-v5", preset="zoo")


def test_a_missing_ale_py_is_one_line_naming_the_extra(monkeypatch):
    from bellmanrl.envs import atari

    monkeypatch.setattr(atari, "PREFIX", "ALEX/")  # as if nothing were registered yet
    monkeypatch.setitem(sys.modules, "ale_py", None)  # and the import failed
    with pytest.raises(UnknownEnvironmentError, match=r"install bellmanrl\[atari\]"):
        atari.register_ale()


@needs_ale
def test_dqn_trains_a_few_hundred_steps_on_pong_from_frames_stored_once():
    from bellmanrl.deep import dqn

    cfg = dqn.Config(env_id="ALE/Pong-v5", total_timesteps=160, learning_starts=100, buffer_size=1000,
                     log_interval=100)
    res = dqn.train(cfg)
    assert res.steps == 160 and res.stop_reason == "done"
    assert res.state["obs_shape"] == [4, 84, 84]


@needs_ale
@pytest.mark.slow
def test_ppo_with_one_shared_cnn_trains_on_pong_saves_resumes_to_the_step_and_evaluates(tmp_path):
    from bellmanrl.deep import ppo
    from bellmanrl.deep.evaluation import evaluate
    from bellmanrl.deep.registry import resolve_config
    from bellmanrl.deep.run import Run

    _, zoo = resolve_config("ppo", "ALE/Pong-v5", preset="zoo")
    assert zoo.share_features_extractor  # the zoo's CnnPolicy: one features extractor for both heads
    cfg = dataclasses.replace(zoo, total_timesteps=128, n_envs=2, n_steps=32, batch_size=32, n_epochs=1)
    run_dir = tmp_path / "pong"
    first = ppo.train(cfg, Run(run_dir, algo="ppo", config=cfg, checkpoint_every=64, tensorboard=False))
    assert first.steps == 128 and first.state["step"] == 128
    keys = first.state["model"].keys()
    assert sum(k.endswith("conv.0.weight") for k in keys) == 1 and "trunk.conv.0.weight" in keys
    assert first.state["model"]["actor.weight"].shape == (6, 512)  # Pong's six actions on the 512 features

    run, state, module, config = Run.resume(run_dir, tensorboard=False)
    assert module is ppo and config.share_features_extractor and int(state["step"]) == 128
    config = dataclasses.replace(config, total_timesteps=256)
    run.config = config
    again = ppo.train(config, run, resume_state=state)
    assert again.steps == 256 and again.state["step"] == 256
    assert first.state["optimizer"]["step"] == 4 and again.state["optimizer"]["step"] == 8  # 4 gradient steps a leg
    report = evaluate(run_dir, episodes=1)
    score = report["returns"][0]
    assert -21 <= score <= 21 and score == int(score)  # a whole game's true score


@needs_ale
def test_a_python_agent_acts_on_the_preprocessed_stacks():
    import bellmanrl

    agent = bellmanrl.DQN("ALE/Pong-v5", seed=0, learning_starts=50, buffer_size=500)
    agent.learn(80)
    env = make_env("ALE/Pong-v5")
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs)
    assert env.action_space.contains(action)
    env.close()


@needs_ale
@pytest.mark.slow
def test_cli_trains_dqn_on_pong_with_the_zoo_preset_evaluates_and_records(tmp_path):
    run = tmp_path / "pong"
    cmd = [sys.executable, "-m", "bellmanrl"]
    p = subprocess.run(cmd + ["train", "dqn", "--env", "ALE/Pong-v5", "--preset", "zoo", "--timesteps", "400",
                              "--set", "learning_starts=200", "--set", "buffer_size=2000", "--run-dir", str(run),
                              "--quiet", "--no-tensorboard"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    p = subprocess.run(cmd + ["evaluate", str(run), "--episodes", "1", "--json"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    import json

    score = json.loads(p.stdout)["returns"][0]
    assert -21 <= score <= 21 and score == int(score)  # a whole game's true score
    out = tmp_path / "pong.mp4"
    p = subprocess.run(cmd + ["record", str(run), "--out", str(out), "--max-steps", "60"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    import imageio.v2 as imageio

    frames = imageio.mimread(out, memtest=False)
    assert len(frames) == 61 and frames[0].shape[:2] == (210, 160)


@needs_ale
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_dqn_and_c51_train_on_pong_on_cuda():
    from bellmanrl.deep import c51, dqn

    for module in (dqn, c51):
        cfg = module.Config(env_id="ALE/Pong-v5", total_timesteps=200, learning_starts=100, buffer_size=1000,
                            device="cuda")
        assert module.train(cfg).steps == 200


# --------------------------------------------------------------------------- a whole skip's frame from palette indices


def _learned_at_most_once_an_index(ale, seen):
    """Each grayscale read of the emulator learns every index on its screen, one never seen among them."""
    assert 1 <= ale.gray_reads <= len(seen)


@needs_cv2
@pytest.mark.parametrize("shape, size", [((210, 160), (84, 84)), ((37, 24), (5, 7))])
def test_the_frame_from_palette_indices_equals_the_gray_max_and_opencvs_shrink_after_every_kind_of_step(shape, size):
    # steps whose screens change in a few rows, in none, in all; colours never seen before coming
    # in the second-to-last screen only and in the last; frames nobody reads (a lost life's FIRE
    # follows) and new games written by other code in between: every frame checked
    import cv2

    from bellmanrl.envs.ale_frame import IndexFrames
    from bellmanrl.envs.area_resize import AreaShrink

    ale = FakeScreen(*shape, palette_size=60, seed=2)
    frames = IndexFrames(ale, AreaShrink(shape, size), 4)
    with pytest.raises(ValueError, match="8-byte words"):
        IndexFrames(FakeScreen(210, 84), AreaShrink((210, 84), (84, 84)), 4)
    rng = np.random.default_rng(3)
    stack = np.zeros((4, *size), dtype=np.uint8)
    seen = set()
    shrink = lambda pooled: cv2.resize(pooled, size[::-1], interpolation=cv2.INTER_AREA)  # noqa: E731

    def next_screen(t):
        if t % 11 == 3:  # every row changes
            ale.screen[:] = rng.choice(ale.colours[:12], shape)
        elif t % 7 != 0:  # a few rows (none every 7th step)
            ale.next_frame(rows=rng.integers(1, 8), colours=8 if t < 120 else None)
        seen.update(np.unique(ale.screen).tolist())

    for t in range(300):
        next_screen(t)
        if t == 60:  # a colour never seen, in the second-to-last screen only
            ale.screen[5, :3] = ale.colours[-1]
            seen.add(int(ale.colours[-1]))
        frames.read_second_last()
        second = ale.gray_of[ale.screen]
        if t == 60:
            ale.screen[5, :3] = ale.screen[5, 3]
        next_screen(t + 1000)
        frames.read_last()
        pooled = np.maximum(second, ale.gray_of[ale.screen])
        if t % 23 == 9:  # a frame nobody reads: only the max, kept for the next frame's shrink
            frames.pool()
        elif t % 37 == 20:  # a new game: the screens and the newest frame written by other code
            next_screen(t + 2000)
            frames.screens[0] = pooled = ale.gray_of[ale.screen]
            frames.screens[1] = second = 0
            frames.stack[-1] = stack[-1] = shrink(pooled)
            frames.written_elsewhere()
        else:
            shift = t % 5 != 4
            frames.frame(shift)
            if shift:
                stack[:-1] = stack[1:].copy()
            stack[-1] = shrink(pooled)
        np.testing.assert_array_equal(frames.screens[0], pooled, err_msg=f"step {t}: the max")
        np.testing.assert_array_equal(frames.screens[1], second, err_msg=f"step {t}: the second-to-last screen")
        np.testing.assert_array_equal(frames.stack, stack, err_msg=f"step {t}: the stack")
    _learned_at_most_once_an_index(ale, seen)


@needs_ale
@needs_cv2
@pytest.mark.parametrize("game", ["ALE/Breakout-v5", "ALE/Pong-v5"])
def test_the_frame_from_palette_indices_equals_the_gray_max_and_opencvs_shrink_on_real_games(game):
    import cv2

    from bellmanrl.envs.ale_frame import IndexFrames
    from bellmanrl.envs.area_resize import AreaShrink
    from bellmanrl.envs.atari import register_ale

    register_ale()
    env = gym.make(game, frameskip=1)
    env.reset(seed=0)
    ale, actions = env.unwrapped.ale, env.unwrapped._action_set
    frames = IndexFrames(ale, AreaShrink((210, 160), (84, 84)), 4)
    gray = np.zeros((2, 210, 160), dtype=np.uint8)
    rng = np.random.default_rng(0)
    for t in range(250):
        a = actions[rng.integers(len(actions))]
        ale.act(a, 1.0)
        ale.act(a, 1.0)
        ale.act(a, 1.0)
        frames.read_second_last()
        ale.getScreenGrayscale(gray[1])
        ale.act(a, 1.0)
        frames.read_last()
        ale.getScreenGrayscale(gray[0])
        frames.frame(shift=True)
        np.testing.assert_array_equal(frames.screens[1], gray[1], err_msg=f"step {t}")
        np.testing.assert_array_equal(frames.screens[0], np.maximum(gray[0], gray[1]), err_msg=f"step {t}")
        want = cv2.resize(np.maximum(gray[0], gray[1]), (84, 84), interpolation=cv2.INTER_AREA)
        np.testing.assert_array_equal(frames.stack[-1], want, err_msg=f"step {t}")
        if ale.game_over():
            env.reset()
            ale.getScreenGrayscale(frames.screens[0])
            frames.screens[1] = 0
            frames.stack[-1] = cv2.resize(frames.screens[0], (84, 84), interpolation=cv2.INTER_AREA)
            frames.written_elsewhere()
    assert frames.palette[1].sum() >= 4  # the game's colours were learned from the emulator
    env.close()


@needs_ale
@pytest.mark.parametrize("frame_skip", [1, 2])
def test_the_pipeline_equals_gymnasiums_wrapper_chain_with_short_frame_skips(frame_skip):
    # the second-to-last frame is the first of the skip (2), or there is none (1: no max)
    seen = _play_both("ALE/Breakout-v5", 300, seed=6, frame_skip=frame_skip)
    assert seen["lost"] >= 1


def test_each_source_column_names_the_destination_columns_it_feeds():
    from bellmanrl.envs.area_resize import AreaShrink

    # 5 columns into 2 (cells of 2.5): columns 0-1 feed column 0, the split column 2 both, 3-4 column 1
    np.testing.assert_array_equal(AreaShrink((5, 5), (2, 2)).x_span, [[0, 0, 0, 1, 1], [0, 0, 1, 1, 1]])
    span = AreaShrink((210, 160), (84, 84)).x_span
    assert span[0, 0] == 0 and span[1, -1] == 83 and (np.diff(span, axis=1) >= 0).all()
    assert (span[1] - span[0] <= 1).all()  # a column feeds at most two (cells wider than a pixel)


@needs_ale
@pytest.mark.parametrize("env_id", ["ALE/SpaceInvaders-v5", "ALE/MsPacman-v5"])
def test_the_pipeline_equals_gymnasiums_wrapper_chain_in_games_that_flicker_and_change_colours(env_id):
    # Space Invaders draws its sprites on alternate frames (what the max over two screens is for);
    # Ms. Pac-Man changes many colours and its maze's palette between levels
    seen = _play_both(env_id, 250, seed=7)  # asserts every step equal
    assert seen["lost"] >= 1  # through a lost life (FIRE after it in Space Invaders: the frame only pooled)
