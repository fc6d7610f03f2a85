"""Atari 2600 games (ale-py) with the standard preprocessing of DQN (Mnih et al. 2015).

An ``ALE/<Game>-v5`` id resolves through :func:`bellmanrl.envs.make` once ale-py is installed
(``pip install bellmanrl[atari]``): :func:`register_ale` registers its games with Gymnasium the
first time such an id is asked for. :func:`make_atari` builds the pipeline Stable-Baselines3's
``AtariWrapper`` builds, from Gymnasium's own wrappers where they exist:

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

__all__ = ["AtariLives", "is_atari_id", "learning_signal", "make_atari", "register_ale"]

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


def make_atari(env_id: str, *, render_mode: str | None = None, noop_max: int = 30, frame_skip: int = 4,
               screen_size: int = 84, frame_stack: int = FRAME_STACK, gym_packages=(), **kwargs):
    """The preprocessed game ``env_id`` (see the module docstring): ``(4, 84, 84)`` uint8 frames.

    ``kwargs`` go to the game (``repeat_action_probability``, ``mode``, ``difficulty``, ...);
    ``frameskip`` is fixed to 1 here, the skipping being done by ``AtariPreprocessing``.
    """
    from bellmanrl.envs.resolve import make

    register_ale()
    kwargs.pop("frameskip", None)
    env = make(env_id, gym_packages=gym_packages, frameskip=1, render_mode=render_mode, **kwargs)
    env = gymnasium.wrappers.AtariPreprocessing(env, noop_max=noop_max, frame_skip=frame_skip, screen_size=screen_size,
                                          terminal_on_life_loss=False, grayscale_obs=True, scale_obs=False)
    env = AtariLives(env)
    return gymnasium.wrappers.FrameStackObservation(env, frame_stack)


def has_lives(env) -> bool:
    """Whether ``env`` (or a wrapper inside it) marks lost lives (:func:`make_atari` built it)."""
    while env is not None:
        if isinstance(env, AtariLives):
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
