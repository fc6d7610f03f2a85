"""Atari 2600 games (ale-py) with the standard preprocessing of DQN (Mnih et al. 2015).

An ``ALE/<Game>-v5`` id resolves through :func:`bellmanrl.envs.make` once ale-py is installed
(``pip install bellmanrl[atari]``): :func:`register_ale` registers its games with Gymnasium the
first time such an id is asked for. :func:`make_atari` builds the pipeline Stable-Baselines3's
``AtariWrapper`` builds. :func:`make_atari_wrappers` builds it from Gymnasium's own wrappers,
the readable definition; :func:`make_atari` returns :class:`AtariPipeline`, which does the same
steps in one wrapper that drives the emulator itself (a quarter less CPU a step) and is tested
equal to the wrapper chain, step for step:

1. ``gymnasium.make(id, frameskip=1)``: ALE v5 games skip 4 frames inside the emulator, with
   no max-pooling; the emulator is asked for every frame so that
2. ``gymnasium.wrappers.AtariPreprocessing`` does the rest: up to ``noop_max = 30`` no-op
   actions after each reset, frame skip 4 with the max over the last two frames (flicker),
   84x84 grayscale uint8 frames;
3. :class:`AtariLives`: presses FIRE after a reset and after each lost life in games that wait
   for it (SB3's ``FireResetEnv``), and marks each step that lost a life in ``info["life_lost"]``;
4. ``gymnasium.wrappers.FrameStackObservation(4)``: observations ``(4, 84, 84)`` uint8, the
   first one of an episode padded with copies of the reset frame.

Sticky actions stay as v5 defines them (``repeat_action_probability = 0.25``, Machado et al.
2018); pass ``repeat_action_probability=0`` for the deterministic games of the 2015 paper.

Rewards and episodes are the *game's*: the environment does not clip rewards and does not end
an episode on a lost life, so logs, ``evaluate`` and ``record`` report true scores of whole
games. What DQN learns from is derived at the learner (:func:`learning_signal`): rewards
clipped to their sign, and a lost life counted as a termination (no bootstrap across it),
which is what SB3's ``ClipRewardEnv`` and ``EpisodicLifeEnv`` give the learner, without
hiding the true score from the log.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from bellmanrl.errors import UnknownEnvironmentError

__all__ = ["AtariLives", "AtariPipeline", "is_atari_id", "learning_signal", "make_atari", "make_atari_wrappers",
           "register_ale"]

#: The prefix of ale-py's Gymnasium ids.
PREFIX = "ALE/"

#: Frames stacked into one observation.
FRAME_STACK = 4


def is_atari_id(env_id: Any) -> bool:
    """Whether ``env_id`` names an ale-py game (``"ALE/Pong-v5"``)."""
    return isinstance(env_id, str) and env_id.strip().startswith(PREFIX)


def register_ale() -> None:
    """Register ale-py's games with Gymnasium (once), or say in one line how to install it."""
    if any(k.startswith(PREFIX) for k in gymnasium.envs.registration.registry):
        return
    try:
        import ale_py
    except ImportError:
        raise UnknownEnvironmentError("Atari games need ale-py: install bellmanrl[atari]") from None
    gymnasium.register_envs(ale_py)


class AtariLives(gymnasium.Wrapper):
    """FIRE after a reset and after a lost life where the game needs it; ``info["life_lost"]``.

    Games such as Breakout wait for FIRE before the ball is served: SB3's ``FireResetEnv``
    presses it on reset (and, with ``EpisodicLifeEnv``, after each lost life, which that
    wrapper turns into a reset). Here the game goes on across lives, so FIRE is pressed after
    each lost life within :meth:`step`, its reward added to the step's.
    """

    def __init__(self, env):
        super().__init__(env)
        meanings = env.unwrapped.get_action_meanings()
        self.fire = meanings.index("FIRE") if "FIRE" in meanings else None
        self.lives = 0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self.fire is not None:
            obs, _, terminated, truncated, info = self.env.step(self.fire)
            if terminated or truncated:
                obs, info = self.env.reset(**kwargs)
        self.lives = int(info.get("lives", 0))
        info["life_lost"] = False
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        lives = int(info.get("lives", 0))
        lost = lives < self.lives
        self.lives = lives
        if lost and self.fire is not None and not (terminated or truncated):
            obs, r2, terminated, truncated, info = self.env.step(self.fire)
            reward += r2
            self.lives = int(info.get("lives", lives))
        info["life_lost"] = bool(lost)
        return obs, reward, terminated, truncated, info


class AtariPipeline(gymnasium.Wrapper, gymnasium.utils.RecordConstructorArgs):
    """The whole pipeline of :func:`make_atari_wrappers` in one wrapper that drives the emulator itself.

    Gymnasium's chain (``AtariPreprocessing``, :class:`AtariLives`, ``FrameStackObservation``)
    goes through ``AtariEnv.step`` once per emulator *frame*, and that call copies the full RGB
    screen every time although only the grayscale screens of the last two frames of a skip are
    used. This wrapper calls ``ale.act`` four times per agent step, reads the grayscale screen
    only where ``AtariPreprocessing`` reads it, and keeps the stack itself: 474 against 642 us
    of CPU a random step of Breakout, 381 against 546 of Pong (16 Dec 2026, loaded machine).
    The screen read and the max-pool plus 84x84 shrink are compiled kernels that give
    ``getScreenGrayscale``'s and ``cv2.resize``'s bytes while redoing only the rows that changed
    since the last frame (:mod:`bellmanrl.envs.ale_gray`, :mod:`bellmanrl.envs.area_resize`):
    inside the pipeline the shrink took 13 us a step against cv2's 59, measured alternately.
    A skip that reads both screens (all but a game's last step) reads them as palette indices
    and builds its frame in two compiled calls over one record (:mod:`bellmanrl.envs.ale_frame`):
    the wrapper's own CPU a random step, all but ``ale.act`` and ``game_over``, fell from 34.1-42.6
    to 17.7-21.8 us in Breakout and from 36.2-45.9 to 17.7-22.0 in Pong (17 Dec 2026, three runs a
    game, the two versions stepped alternately in blocks of 1000 steps in one process, 20k steps
    each, load 0.8-1.8; medians of the blocks 16.2-19.3 against 31.8-37.6 in Breakout).
    It draws the same random numbers (the no-op count from the game's ``np_random``, sticky
    actions inside the emulator) in the same order, so it returns the same observations,
    rewards, ends and lives as the wrapper chain, step for step (``tests/test_atari.py``
    checks it on fixed seeds and action sequences, through lost lives, game overs and
    truncations). ``ale_py``'s C++ ``AtariVectorEnv`` was measured too and not taken: it
    presses FIRE only on a reset (with the game going on across lives, not after a lost life),
    draws its no-ops from its own generator, and took more CPU a step than this wrapper
    (771 and 467 us, Breakout and Pong, one worker thread).
    """

    def __init__(self, env, *, noop_max: int = 30, frame_skip: int = 4, screen_size: int = 84,
                 frame_stack: int = FRAME_STACK):
        gymnasium.utils.RecordConstructorArgs.__init__(self, noop_max=noop_max, frame_skip=frame_skip,
                                                       screen_size=screen_size, frame_stack=frame_stack)
        gymnasium.Wrapper.__init__(self, env)
        game = env.unwrapped
        if getattr(game, "_frameskip", None) != 1:
            raise ValueError("AtariPipeline skips frames itself: make the game with frameskip=1")
        if noop_max < 0 or frame_skip < 1 or screen_size < 1 or frame_stack < 1:
            raise ValueError(f"AtariPipeline needs noop_max >= 0 and positive sizes, got noop_max={noop_max}, "
                             f"frame_skip={frame_skip}, screen_size={screen_size}, frame_stack={frame_stack}")
        self.ale = game.ale
        self.action_set = game._action_set
        meanings = game.get_action_meanings()
        if noop_max > 0 and meanings[0] != "NOOP":
            raise ValueError("no-op starts need the game's action 0 to be NOOP")
        self.fire = meanings.index("FIRE") if "FIRE" in meanings else None
        self.noop_max, self.frame_skip, self.size = int(noop_max), int(frame_skip), (int(screen_size), int(screen_size))
        height, width = self.ale.getScreenDims()
        self.lives = 0
        from bellmanrl.envs.ale_frame import IndexFrames
        from bellmanrl.envs.ale_gray import GrayScreen
        from bellmanrl.envs.area_resize import AreaShrink, supported

        if supported(height, screen_size) and supported(width, screen_size) and not (
                height % screen_size == 0 and width % screen_size == 0):
            self._shrink = AreaShrink((height, width), self.size)
        else:  # enlarging, or integer scales: OpenCV's other paths
            self._shrink = None
        if self._shrink is not None and width % 8 == 0:  # a whole skip's frame in two compiled calls
            self._fast = IndexFrames(self.ale, self._shrink, frame_stack)
            self.screens, self.stack = self._fast.screens, self._fast.stack
            self._reads = self._fast.read_second_last, self._fast.read_last
        else:
            self._fast = None
            self.screens = np.zeros((2, height, width), dtype=np.uint8)  # the last two frames of a skip
            self.stack = np.zeros((frame_stack, screen_size, screen_size), dtype=np.uint8)
            self._reads = (lambda: self._gray.read(self.screens[1])), (lambda: self._gray.read(self.screens[0]))
        self._gray = GrayScreen(self.ale, palette=None if self._fast is None else self._fast.palette)
        self.observation_space = gymnasium.spaces.Box(0, 255, self.stack.shape, np.uint8)

    def _frame(self, whole_skip: bool, shift: bool) -> None:
        """The stack shifted by one (``shift``), the max over the last two screens (left in
        ``screens[0]``) shrunk to 84x84 into its newest slot (``AtariPreprocessing._get_obs``).

        After a skip that read both screens (``whole_skip``) :mod:`bellmanrl.envs.ale_frame` does
        it all; otherwise (a skip ended early, a new game without FIRE) :mod:`bellmanrl.envs.area_resize`
        gives OpenCV's bytes, or OpenCV itself for the shapes it computes another way.
        """
        if whole_skip and self._fast is not None:
            self._fast.frame(shift)
            return
        if shift:
            self.stack[:-1] = self.stack[1:]
        out = self.stack[-1]
        if self._shrink is not None:
            self._shrink(self.screens[0], self.screens[1], out)
            if self._fast is not None:
                self._fast.written_elsewhere()
            return
        import cv2  # the atari extra's; AtariPreprocessing resizes with it too

        self._pool()
        out[:] = cv2.resize(self.screens[0], self.size, interpolation=cv2.INTER_AREA)

    def _pool(self) -> None:
        """The max over the last two screens of a skip into ``screens[0]``, as ``AtariPreprocessing._get_obs``
        leaves it, for a frame nobody reads (a step ended early reuses that buffer)."""
        if self._fast is not None:
            self._fast.pool()
        elif self.frame_skip > 1:
            np.maximum(self.screens[0], self.screens[1], out=self.screens[0])

    def _skip(self, action: int) -> tuple[float, bool, bool]:
        """One agent step: ``frame_skip`` emulator frames, the last two screens kept (``AtariPreprocessing.step``)."""
        ale, a, k = self.ale, self.action_set[action], self.frame_skip
        read_second_last, read_last = self._reads
        reward, terminated, truncated = 0.0, False, False
        for t in range(k):
            reward += ale.act(a, 1.0)
            if ale.game_over():  # terminated or truncated: which one, asked only here
                terminated, truncated = ale.game_over(with_truncation=False), ale.game_truncated()
                break
            if t == k - 2:
                read_second_last()
            elif t == k - 1:
                read_last()
        return reward, terminated, truncated

    def _info(self, life_lost: bool) -> dict[str, Any]:
        ale = self.ale
        return {"lives": self.lives, "episode_frame_number": ale.getEpisodeFrameNumber(),
                "frame_number": ale.getFrameNumber(), "life_lost": life_lost}

    def _new_game(self, seed, options) -> None:
        """Reset, then 1 to ``noop_max`` no-ops drawn from the game's generator (``AtariPreprocessing.reset``);
        the screens hold the game's first frame (its max with the zeroed second screen is itself)."""
        self.env.reset(seed=seed, options=options)
        game, noop = self.env.unwrapped, self.action_set[0]
        noops = game.np_random.integers(1, self.noop_max + 1) if self.noop_max > 0 else 0
        for _ in range(noops):
            self.ale.act(noop, 1.0)
            if self.ale.game_over(with_truncation=False) or self.ale.game_truncated():
                self.env.reset(seed=seed, options=options)
        self._gray.read(self.screens[0])
        self.screens[1].fill(0)
        if self._fast is not None:
            self._fast.written_elsewhere()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._new_game(seed, options)  # its frame is the observation only where no FIRE follows
        whole_skip = False
        if self.fire is not None:  # AtariLives.reset: serve the ball
            _, terminated, truncated = self._skip(self.fire)
            whole_skip = not (terminated or truncated)
            if not whole_skip:
                self._new_game(seed, options)
        self.lives = self.ale.lives()
        self._frame(whole_skip, shift=False)
        self.stack[:-1] = self.stack[-1]  # FrameStackObservation pads with the reset frame
        return self.stack.copy(), self._info(False)

    def step(self, action):
        reward, terminated, truncated = self._skip(int(action))
        lives = self.ale.lives()
        lost = lives < self.lives
        self.lives = lives
        if lost and self.fire is not None and not (terminated or truncated):  # AtariLives.step
            self._pool()  # this step's frame, replaced by FIRE's: only its max stays, in screens[0]
            r2, terminated, truncated = self._skip(self.fire)
            reward += r2
            self.lives = self.ale.lives()
        self._frame(not (terminated or truncated), shift=True)
        return self.stack.copy(), reward, terminated, truncated, self._info(bool(lost))


def _game(env_id: str, gym_packages, render_mode, kwargs):
    from bellmanrl.envs.resolve import make

    register_ale()
    kwargs.pop("frameskip", None)
    return make(env_id, gym_packages=gym_packages, frameskip=1, render_mode=render_mode, **kwargs)


def make_atari(env_id: str, *, render_mode: str | None = None, noop_max: int = 30, frame_skip: int = 4,
               screen_size: int = 84, frame_stack: int = FRAME_STACK, gym_packages=(), **kwargs):
    """The preprocessed game ``env_id`` (see the module docstring): ``(4, 84, 84)`` uint8 frames.

    ``kwargs`` go to the game (``repeat_action_probability``, ``mode``, ``difficulty``, ...);
    ``frameskip`` is fixed to 1 here, the skipping being done by the pipeline. The pipeline is
    :class:`AtariPipeline`, the same steps as :func:`make_atari_wrappers` in one wrapper.
    """
    env = _game(env_id, gym_packages, render_mode, kwargs)
    return AtariPipeline(env, noop_max=noop_max, frame_skip=frame_skip, screen_size=screen_size,
                         frame_stack=frame_stack)


def make_atari_wrappers(env_id: str, *, render_mode: str | None = None, noop_max: int = 30, frame_skip: int = 4,
                        screen_size: int = 84, frame_stack: int = FRAME_STACK, gym_packages=(), **kwargs):
    """:func:`make_atari` built from Gymnasium's wrappers: the definition :class:`AtariPipeline` is checked against.

    Slower (one ``AtariEnv.step`` per emulator frame); kept as the readable reference of what
    each step does and for the test that the two agree.
    """
    env = _game(env_id, gym_packages, render_mode, kwargs)
    env = gymnasium.wrappers.AtariPreprocessing(env, noop_max=noop_max, frame_skip=frame_skip, screen_size=screen_size,
                                          terminal_on_life_loss=False, grayscale_obs=True, scale_obs=False)
    env = AtariLives(env)
    return gymnasium.wrappers.FrameStackObservation(env, frame_stack)


def has_lives(env) -> bool:
    """Whether ``env`` (or a wrapper inside it) marks lost lives (:func:`make_atari` built it)."""
    while env is not None:
        if isinstance(env, (AtariLives, AtariPipeline)):
            return True
        env = getattr(env, "env", None)
    return False


def learning_signal(rewards: np.ndarray, terminated: np.ndarray, life_lost: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """What a learner trains on: rewards clipped to their sign, a lost life counted as terminal.

    ``life_lost is None`` (not an Atari pipeline) returns both unchanged. Clipping keeps one
    learning rate good across games whose scores differ by orders of magnitude (Mnih et al.
    2015, Methods); ending the bootstrap at a lost life tells the value that losing one is bad.
    """
    if life_lost is None:
        return rewards, terminated
    return np.sign(rewards), terminated | life_lost
