"""The bookkeeping around a value-based learner's loop (DQN, C51, QR-DQN, Rainbow).

Each algorithm file keeps its network, its acting rule, its update and the order of its loop;
:class:`ReplayLoop` holds what they do identically around them: the seeded streams
(exploration, replay), the environments and the replay (uniform or prioritized, with n-step
windows), the counters a checkpoint saves and a resume restores, the acting phase of
``train_freq`` vector steps between two training phases (:meth:`ReplayLoop.collect`), and the
schedule of the log rows (every ``log_interval`` environment steps).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from bellmanrl.deep import envs as envs_mod
from bellmanrl.deep.replay import NStepWindows, make_replay, step_into_replay, step_one_into_replay
from bellmanrl.deep.run import Run, capture_rng, restore_rng, set_torch_threads
from bellmanrl.errors import CheckpointError, ConfigError


def discrete_spaces(envs) -> tuple[tuple[int, ...], int]:
    """``(observation shape, number of actions)`` of a vector env; a Q learner needs discrete actions."""
    import gymnasium as gym

    act_space = envs.single_action_space
    if not isinstance(act_space, gym.spaces.Discrete):
        raise ConfigError(f"DQN needs discrete actions; this environment's action space is {act_space} "
                          f"(use ppo, a2c or reinforce for continuous actions)")
    return tuple(envs.single_observation_space.shape), int(act_space.n)


def uniform_actions(rng: np.random.Generator, n_actions: int, n_envs: int) -> np.ndarray:
    """``rng.integers(0, n_actions, size=n_envs)``, for one environment drawn as a scalar.

    The numbers and the generator's state afterwards are the same (``tests/test_deep_dqn_variants.py``);
    NumPy's sized draw costs 6 us against 1.3 for a scalar, a sixth of the zoo case's own loop
    around the Atari emulator before learning starts (16 Dec 2026).
    """
    if n_envs == 1:
        return np.array([rng.integers(0, n_actions)])
    return rng.integers(0, n_actions, size=n_envs)


def check_device(device: str) -> torch.device:
    """``device`` as a torch device; :class:`ConfigError` for CUDA where torch sees none."""
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("device 'cuda' asked for but torch sees no CUDA device (this build is CPU-only?)")
    return torch.device(device)


class ReplayLoop:
    """Environments, replay, random streams and counters of one value-based run.

    Made at the top of ``train``: it names the run (an in-memory :class:`Run` when ``run`` is
    None), sets torch's threads and seed, splits the seed into the exploration and replay
    streams, makes ``config.n_envs`` environments and the replay that fits them. Then the
    algorithm builds its networks (``obs_shape``, ``n_actions``), calls :meth:`begin`, and
    loops on :meth:`collect` and its own training phase inside ``with loop:`` (which closes the
    environments, also on an exception); :meth:`state` is its checkpoint.
    """

    def __init__(self, config, run: Run | None, name: str, env_fn: Callable | None = None):
        c = self.config = config
        self.run = run if run is not None else Run(None, algo=name, config=config)
        if not self.run.algo:
            self.run.algo, self.run.config = name, config
        self.name = name
        set_torch_threads(c.torch_threads)
        self.device = check_device(c.device)
        torch.manual_seed(c.seed)
        seeds = np.random.SeedSequence(c.seed).spawn(2)
        self.rng_explore = np.random.default_rng(seeds[0])
        self.rng_replay = np.random.default_rng(seeds[1])
        self.envs = envs_mod.make_vec_env(c.env_id, c.n_envs, env_kwargs=c.env_kwargs, env_fn=env_fn,
                                          gym_packages=c.gym_packages)
        self.obs_shape, self.n_actions = discrete_spaces(self.envs)
        self.obs_dtype = np.uint8 if len(self.obs_shape) == 3 else np.float32
        self.buffer = make_replay(c, self.obs_shape, self.rng_replay, self.obs_dtype)
        self.windows = NStepWindows(c.n_envs, c.n_step, c.gamma) if c.n_step > 1 else None
        self.gamma = np.float32(c.gamma)
        #: One environment, frames stored once, one-step transitions (the learners on one Atari
        #: game): :meth:`collect` steps it with :func:`step_one_into_replay`, the same transitions.
        self.one_env_frames = c.n_envs == 1 and self.windows is None and self.buffer.frames is not None
        if self.one_env_frames:  # each observation is read before the next step only (act, the store's start)
            self.envs.copy = False
        self.stats = envs_mod.EpisodeStats(c.n_envs)
        self.step, self.vec_calls, self.n_updates, self.episodes = 0, 0, 0, 0
        self.obs: np.ndarray | None = None
        self.next_log = 0

    def __enter__(self) -> "ReplayLoop":
        return self

    def __exit__(self, *exc) -> None:
        self.envs.close()

    def begin(self, resume_state: dict | None, net: torch.nn.Module, target: torch.nn.Module | None, optimizer,
              generators: dict[str, torch.Generator] | None = None) -> None:
        """Take the algorithm's ``net``, ``target`` (None: no target network), ``optimizer`` and
        other torch ``generators`` (saved under their names) for :meth:`state`; restore them, the
        streams, counters and replay from ``resume_state`` when resuming; reset the environments
        with the seed of the step reached."""
        self.net, self.target, self.optimizer, self.generators = net, target, optimizer, dict(generators or {})
        if resume_state is not None:
            try:
                net.load_state_dict(resume_state["model"])
                if target is not None:
                    target.load_state_dict(resume_state["target"])
                optimizer.load_state_dict(resume_state["optimizer"])
                for key, gen in self.generators.items():
                    gen.set_state(resume_state[key])
                restore_rng(resume_state["rng"], {"explore": self.rng_explore, "replay": self.rng_replay})
                self.step = int(resume_state["step"])
                self.vec_calls, self.n_updates = int(resume_state["vec_calls"]), int(resume_state["n_updates"])
                self.episodes = int(resume_state.get("episodes", 0))  # older checkpoints did not count them
            except (KeyError, RuntimeError, ValueError, TypeError) as exc:
                raise CheckpointError(f"checkpoint does not fit this {self.name} config: {exc}") from exc
            if "replay" in resume_state:
                self.buffer.load_state_dict(resume_state["replay"])
        c = self.config
        self.obs = envs_mod.reset(self.envs, envs_mod.episode_seed(c.seed, self.step)).astype(self.obs_dtype, copy=False)
        self.next_log = (self.step // c.log_interval + 1) * c.log_interval

    def state(self) -> dict:
        """The checkpoint: network, target, optimizer and generator states, counters, random
        streams, spaces, and the replay when the run saves it."""
        state = {
            "model": self.net.state_dict(), "optimizer": self.optimizer.state_dict(),
            **{key: gen.get_state() for key, gen in self.generators.items()},
            "step": self.step, "vec_calls": self.vec_calls, "n_updates": self.n_updates, "episodes": self.episodes,
            "rng": capture_rng({"explore": self.rng_explore, "replay": self.rng_replay}),
            "obs_shape": list(self.obs_shape), "n_actions": self.n_actions,
        }
        if self.target is not None:
            state["target"] = self.target.state_dict()
        if self.run.save_replay:
            state["replay"] = self.buffer.state_dict()
        return state

    def collect(self, act: Callable[[np.ndarray, int, int], np.ndarray], sync_target: Callable[[], None] | None) -> None:
        """The acting phase: ``train_freq`` vector steps (fewer at the end of the budget) stored in
        the replay, finished episodes logged.

        Actions are uniform random before ``learning_starts``, then ``act(obs, step, episodes)``;
        ``sync_target`` (None without a target network) runs every ``target_update_interval``
        environment steps (at least every vector step).
        """
        c, run, stats = self.config, self.run, self.stats
        target_every = max(c.target_update_interval // c.n_envs, 1)
        rng, buffer, windows, gamma, obs_dtype = self.rng_explore, self.buffer, self.windows, self.gamma, self.obs_dtype
        envs, n_actions, one_env_frames = self.envs, self.n_actions, self.one_env_frames
        obs, step, vec_calls, episodes = self.obs, self.step, self.vec_calls, self.episodes
        for _ in range(c.train_freq):
            if one_env_frames:  # scalars throughout; the uniform draw is uniform_actions' for one env
                action = rng.integers(0, n_actions) if step < c.learning_starts else act(obs, step, episodes)[0]
                obs, reward, done = step_one_into_replay(envs, obs, action, buffer, gamma, obs_dtype)
                ended = stats.update_one(reward, done)
            else:
                actions = (uniform_actions(rng, n_actions, c.n_envs) if step < c.learning_starts
                           else act(obs, step, episodes))
                obs, rewards, done = step_into_replay(envs, obs, actions, buffer, windows, gamma, obs_dtype)
                ended = stats.update(rewards, done)
            step += c.n_envs
            vec_calls += 1
            for ret, length in ended:
                run.log_episode(step, ret, length)
                episodes += 1
            if sync_target is not None and vec_calls % target_every == 0:
                sync_target()
            if step >= c.total_timesteps:
                break
        self.obs, self.step, self.vec_calls, self.episodes = obs, step, vec_calls, episodes

    def ready_to_train(self) -> bool:
        """Past ``learning_starts`` with a full minibatch in the replay."""
        return self.step > self.config.learning_starts and len(self.buffer) >= self.config.batch_size

    def log_due(self) -> bool:
        return self.step >= self.next_log

    def log(self, row: dict) -> None:
        """Log ``row`` at the step it was due, and schedule the next one."""
        self.run.log_scalars(self.next_log, row)
        interval = self.config.log_interval
        self.next_log = (self.step // interval + 1) * interval
