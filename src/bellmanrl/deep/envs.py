"""Vectorized environments for the deep learners: creation, seeding, autoreset, episode stats.

All deep algorithms use :func:`make_vec_env`, a lean equivalent of
``gymnasium.vector.SyncVectorEnv`` in **SAME_STEP** autoreset mode (:class:`SameStepVectorEnv`): when an episode ends, ``step`` returns the first observation of
the next episode in ``obs`` and the real last observation in ``info["final_obs"]``. Every
returned step is then a real transition; :func:`real_next_obs` puts the final observations
back so that a truncated episode bootstraps from where it actually stopped.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import numpy as np

from bellmanrl.errors import ConfigError, SpaceError


def check_env_id(env_id: str, gym_packages=()) -> str:
    """The registered id ``env_id`` resolves to (``module:`` prefixes and ``gym_packages``
    imported); :class:`UnknownEnvironmentError` (one clear line) when there is none."""
    from bellmanrl.envs import resolve_id

    return resolve_id(env_id, gym_packages)


def is_image_space(space) -> bool:
    """A ``Box`` of rank 3: an image, ``(H, W, C)`` or ``(C, H, W)``, given to the CNN."""
    import gymnasium as gym

    return isinstance(space, gym.spaces.Box) and len(space.shape) == 3


def prepare_observations(env):
    """``env`` with observations a deep agent can take, or :class:`SpaceError` naming what to do.

    - ``Box`` vectors and images (rank 3, channels first or last) pass unchanged; an ``(H, W)``
      uint8 image gets a channel axis;
    - ``Discrete``, ``MultiDiscrete``, ``MultiBinary`` are one-hot / flattened
      (``gymnasium.wrappers.FlattenObservation``), so a state index reaches the network as a
      one-hot vector rather than as a number;
    - ``Dict`` and ``Tuple`` of those are flattened into one vector; one holding an image is
      refused (flattening would destroy its layout).
    """
    import gymnasium as gym
    from gymnasium import spaces

    space = env.observation_space
    if isinstance(space, spaces.Box):
        if len(space.shape) == 2 and space.dtype == np.uint8:
            return gym.wrappers.ReshapeObservation(env, (*space.shape, 1))
        if len(space.shape) > 3:
            raise SpaceError(f"observations of shape {space.shape} are not supported: deep agents take vectors "
                             f"or images (H, W, C) / (C, H, W); wrap the env to reshape them")
        return env
    if isinstance(space, (spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)):
        return gym.wrappers.FlattenObservation(env)
    if isinstance(space, (spaces.Dict, spaces.Tuple)):
        leaves = list(_leaves(space))
        for leaf in leaves:
            if isinstance(leaf, spaces.Box) and len(leaf.shape) >= 2:
                raise SpaceError(f"{type(space).__name__} observations holding an image {leaf.shape} are not supported: "
                                 f"wrap the env to return the image alone (or a flat vector)")
            if not isinstance(leaf, (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)):
                raise SpaceError(f"{type(space).__name__} observations holding {leaf} are not supported: "
                                 f"deep agents take Box, Discrete, MultiDiscrete and MultiBinary parts")
        return gym.wrappers.FlattenObservation(env)
    raise SpaceError(f"observation space {space} is not supported by deep agents: they take Box, Discrete, "
                     f"MultiDiscrete, MultiBinary, or Dict/Tuple of those; wrap the env to return one of these")


def _leaves(space):
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        for sub in space.spaces.values():
            yield from _leaves(sub)
    elif isinstance(space, spaces.Tuple):
        for sub in space.spaces:
            yield from _leaves(sub)
    else:
        yield space


def make_env(env_id: str, render_mode: str | None = None, env_kwargs: dict[str, Any] | None = None,
             wrappers: list[Callable] | None = None, gym_packages=()):
    """One environment for a deep agent, through :func:`bellmanrl.envs.make` (the one door),
    with its observations prepared (:func:`prepare_observations`). An ``ALE/`` id gets the
    standard Atari pipeline instead (:func:`bellmanrl.envs.atari.make_atari`): 84x84 grayscale
    frames, frame skip 4, no-op starts, FIRE where needed, 4 frames stacked, true rewards."""
    from bellmanrl.envs import make
    from bellmanrl.envs.atari import is_atari_id, make_atari

    kwargs = dict(env_kwargs or {})
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    if is_atari_id(env_id):  # an ALE id: the standard Atari pipeline, chosen by the id
        env = make_atari(env_id, gym_packages=gym_packages, **kwargs)
    else:
        env = prepare_observations(make(env_id, gym_packages=gym_packages, **kwargs))
    for w in wrappers or []:
        env = w(env)
    return env


def env_fn_for(config) -> Callable:
    """A zero-argument factory of the environment of a deep Config (``env_id``, ``env_kwargs``,
    ``gym_packages``)."""
    env_id = config.env_id
    kwargs = dict(getattr(config, "env_kwargs", None) or {})
    packages = tuple(getattr(config, "gym_packages", ()) or ())
    return lambda: make_env(env_id, env_kwargs=kwargs, gym_packages=packages)


def make_vec_env(env_id: str, n_envs: int = 1, seed: int | None = None, env_kwargs: dict | None = None,
                 env_fn: Callable | None = None, gym_packages=()):
    """``n_envs`` copies of ``env_id`` in one :class:`SameStepVectorEnv`.

    ``env_fn`` (a zero-argument factory) replaces building by id: user environments and tests
    pass it; its environments get the same observation preparation. The envs are not reset
    here: call :func:`reset` with a seed.
    """
    if n_envs < 1:
        raise ConfigError(f"n_envs must be >= 1, got {n_envs}")
    if env_fn is None:
        def env_fn():
            return make_env(env_id, env_kwargs=env_kwargs, gym_packages=gym_packages)
    else:
        user_fn = env_fn

        def env_fn():
            from bellmanrl.envs import make

            return prepare_observations(make(user_fn))
    first = env_fn()  # fails early with one clear line
    return SameStepVectorEnv([lambda: first] + [env_fn for _ in range(n_envs - 1)])


class SameStepVectorEnv:
    """Environments stepped one after the other in this process, with SAME_STEP autoreset.

    The same contract as ``gymnasium.vector.SyncVectorEnv(..., autoreset_mode=SAME_STEP)``
    for what the learners use: ``reset(seed=s)`` seeds env ``i`` with ``s + i``; ``step``
    returns batched ``obs, rewards (float64), terminated, truncated, info``; an env whose
    episode ended is reset at once, its next episode's first observation is in ``obs`` and
    the real last one in ``info["final_obs"][i]`` (mask ``info["_final_obs"]``). What it
    leaves out is the merging of every step's info dicts into arrays, which none of the
    learners reads: a vector step of one CartPole took 8.2 us against gymnasium's 16.4 us,
    of eight 57.9 us against 68.0 us (measured here, 20k random steps). ``copy = False``
    returns the internal observation array (overwritten by the next step) instead of a fresh
    one; :meth:`step_one` is the step of a vector of one with scalars for the reward and ends.
    """

    def __init__(self, env_fns: list[Callable]):
        from gymnasium.vector.utils import batch_space

        self.envs = [fn() for fn in env_fns]
        self.num_envs = len(self.envs)
        first = self.envs[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = getattr(first, "metadata", {})
        self.render_mode = getattr(first, "render_mode", None)
        self.copy = True
        self._obs = np.zeros(self.observation_space.shape, dtype=self.observation_space.dtype)
        from bellmanrl.envs.atari import has_lives

        #: Per env, whether its last step lost a life (Atari games; None for other environments):
        #: the learners count it as a termination (:func:`bellmanrl.envs.atari.learning_signal`).
        self.life_lost = np.zeros(self.num_envs, dtype=bool) if has_lives(first) else None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        for i, env in enumerate(self.envs):
            self._obs[i], _ = env.reset(seed=None if seed is None else int(seed) + i, options=options)
        return (self._obs.copy() if self.copy else self._obs), {}

    def step(self, actions):
        n = self.num_envs
        rewards = np.zeros(n, dtype=np.float64)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        info: dict[str, Any] = {}
        out = self._out()
        for i in range(n):
            out[i], rewards[i], terminated[i], truncated[i], info = self._step_env(i, actions[i], info)
        return out, rewards, terminated, truncated, info

    def step_one(self, action):
        """:meth:`step` of a one-environment vector with the reward and ends as Python scalars:
        ``obs (1, ...), reward, terminated, truncated, info``.

        For the loops that step one environment: three arrays of one element built and read
        back again cost more than the learner's own bookkeeping of that step. With ``copy``
        False the observation is the environment's own array (with a leading axis, valid until
        its next step) where it has the space's dtype and shape and is contiguous: no copy at
        all, 28 KB an Atari step.
        """
        o, reward, terminated, truncated, info = self._step_env(0, action, {})
        like = self._obs
        if not self.copy and type(o) is np.ndarray and o.dtype == like.dtype and o.shape == like.shape[1:] \
                and o.flags.c_contiguous:
            return o[np.newaxis], reward, terminated, truncated, info
        out = self._out()
        out[0] = o
        return out, reward, terminated, truncated, info

    def _out(self) -> np.ndarray:
        """Where a step's observations go: a fresh array (copied there once, not into :attr:`_obs`
        and then out of it), or :attr:`_obs` itself when ``copy`` is False."""
        return np.empty_like(self._obs) if self.copy else self._obs

    def _step_env(self, i: int, action, info: dict):
        """Env ``i``'s step, reset at once when its episode ended (its last observation put in
        ``info``, made on the first end of the vector step); its life lost noted."""
        env = self.envs[i]
        o, r, te, tr, inf = env.step(action)
        if self.life_lost is not None:
            self.life_lost[i] = inf.get("life_lost", False)
        if te or tr:
            if not info:
                n = self.num_envs
                info = {"final_obs": np.full(n, None, dtype=object), "_final_obs": np.zeros(n, dtype=bool)}
            info["final_obs"][i] = o
            info["_final_obs"][i] = True
            o, _ = env.reset()
        return o, r, te, tr, info

    def close(self) -> None:
        for env in self.envs:
            env.close()


def reset(envs, seed: int) -> np.ndarray:
    """Reset with seeds ``seed, seed+1, ...`` (one per env) and seed the action space too."""
    obs, _ = envs.reset(seed=int(seed))
    envs.action_space.seed(int(seed))
    return obs


def final_obs(info: dict, mask: np.ndarray, obs_shape) -> np.ndarray:
    """The real last observations of the environments in ``mask`` (SAME_STEP autoreset), stacked."""
    final = info["final_obs"]
    return np.stack([np.asarray(final[i], dtype=np.float32).reshape(obs_shape) for i in np.flatnonzero(mask)])


def real_next_obs(next_obs: np.ndarray, terminated: np.ndarray, truncated: np.ndarray, info: dict) -> np.ndarray:
    """``next_obs`` with the rows of finished episodes replaced by their real final observation."""
    done = terminated | truncated
    if not np.count_nonzero(done):  # a third of ndarray.any's cost on a few flags, once a step
        return next_obs
    out = next_obs.copy()
    out[done] = final_obs(info, done, next_obs.shape[1:])
    return out


class EpisodeStats:
    """Running return and length per env; ``update`` yields the episodes that just ended."""

    def __init__(self, n_envs: int):
        self.returns = np.zeros(n_envs, dtype=np.float64)
        self.lengths = np.zeros(n_envs, dtype=np.int64)

    def update(self, rewards: np.ndarray, done: np.ndarray) -> list[tuple[float, int]]:
        return [(ret, length) for _, ret, length in self.update_indexed(rewards, done)]

    def update_indexed(self, rewards: np.ndarray, done: np.ndarray) -> list[tuple[int, float, int]]:
        """:meth:`update`, each ended episode with the index of its env: ``(env, return, length)``."""
        self.returns += rewards
        self.lengths += 1
        if not np.count_nonzero(done):  # as real_next_obs: cheaper than ndarray.any, once a step
            return []
        idx = np.flatnonzero(done)
        ended = [(int(i), float(self.returns[i]), int(self.lengths[i])) for i in idx]
        self.returns[idx] = 0.0
        self.lengths[idx] = 0
        return ended

    def update_one(self, reward: float, done: bool) -> tuple[tuple[float, int], ...]:
        """:meth:`update` for one env, from a scalar reward and end: the ended episode, or ``()``.

        The same sums (float64) as :meth:`update` without its four array operations: 0.3 us a
        step against 2.3 (17 Dec 2026, warm caches).
        """
        returns, lengths = self.returns, self.lengths
        returns[0] += reward
        lengths[0] += 1
        if not done:
            return ()
        ended = float(returns[0]), int(lengths[0])
        returns[0], lengths[0] = 0.0, 0
        return (ended,)

    def reset(self) -> None:
        self.returns[:] = 0.0
        self.lengths[:] = 0


def episode_seed(seed: int, step: int) -> int:
    """The env seed used when (re)starting at global ``step``: the run seed at step 0."""
    return int(seed) if step == 0 else int(np.random.SeedSequence([int(seed), int(step)]).generate_state(1)[0])


# --------------------------------------------------------------------------- for the networks


def make_envs(env_id: str, n_envs: int, seed: int, step: int = 0, *, env_kwargs: dict | None = None,
              gym_packages=(), env_fn: Callable | None = None):
    """``n_envs`` copies of ``env_id`` (:func:`bellmanrl.deep.envs.make_vec_env`, SAME_STEP
    autoreset), reset with the seed of global ``step`` (the run seed at step 0, a seed derived
    from ``(seed, step)`` on resume). ``env_fn`` replaces building by id. Returns ``(envs, first_obs)``."""
    envs = make_vec_env(env_id, n_envs, env_kwargs=env_kwargs, env_fn=env_fn, gym_packages=tuple(gym_packages or ()))
    obs = reset(envs, episode_seed(seed, step))
    return envs, obs


class SpaceInfo(NamedTuple):
    """What the policy-gradient networks need to know of a vector env's single spaces."""

    obs_dim: int
    discrete: bool
    act_dim: int
    low: np.ndarray | None
    high: np.ndarray | None
    image: tuple[int, ...] | None = None
    """The observation's image shape (rank 3, channels first or last), else None."""


def space_info(envs) -> SpaceInfo:
    """:class:`SpaceInfo` of a vector env's single spaces (observations already prepared)."""
    from gymnasium import spaces

    obs_space = envs.single_observation_space
    act_space = envs.single_action_space
    if not isinstance(obs_space, spaces.Box):
        raise ConfigError(f"policy-gradient algorithms need Box observations, got {obs_space}")
    obs_dim = int(np.prod(obs_space.shape))
    image = tuple(int(d) for d in obs_space.shape) if len(obs_space.shape) == 3 else None
    if isinstance(act_space, spaces.Discrete):
        return SpaceInfo(obs_dim, True, int(act_space.n), None, None, image)
    if isinstance(act_space, spaces.Box):
        return SpaceInfo(obs_dim, False, int(np.prod(act_space.shape)), act_space.low.astype(np.float32),
                         act_space.high.astype(np.float32), image)
    raise ConfigError(f"unsupported action space {act_space}: Discrete or Box only")


def spaces_of(config) -> SpaceInfo:
    """:func:`space_info` of one fresh environment of ``config`` (for ``make_policy``, without a vector env)."""
    env = env_fn_for(config)()
    try:
        return space_info(SameStepVectorEnv([lambda: env]))
    finally:
        env.close()


def start_training(config, run, resume_state: dict | None, env_fn, algo: str):
    """The first lines of a single-seed ``train``: ``(run, step, envs, obs, info)``.

    An in-memory :class:`~bellmanrl.deep.run.Run` when ``run`` is None, torch's threads and
    seed set from ``config``, the step to resume from (0 for a new run), and ``config.n_envs``
    environments reset from that step (:func:`make_envs`) with their :func:`space_info`.
    """
    import torch

    from bellmanrl.deep.run import Run, set_torch_threads

    run = run if run is not None else Run(None, algo=algo, config=config)
    set_torch_threads(config.torch_threads)
    torch.manual_seed(config.seed)
    step = int(resume_state["step"]) if resume_state else 0
    envs, obs = make_envs(config.env_id, config.n_envs, config.seed, step, env_kwargs=config.env_kwargs,
                          gym_packages=config.gym_packages, env_fn=env_fn)
    return run, step, envs, obs, space_info(envs)
