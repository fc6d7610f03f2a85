"""Deep agents driven from Python: ``PPO(env).learn(n).predict(obs)``, as Stable-Baselines3 users expect.

An agent is a thin handle on what the CLI already does, so both read and write the same things:

- construction resolves the Config like ``bellmanrl train`` (defaults < ``preset`` < keyword
  hyperparameters, :func:`bellmanrl.deep.registry.resolve_config`); an unknown keyword is a
  one-line :class:`~bellmanrl.errors.ConfigError` naming the closest field;
- :meth:`DeepAgent.learn` calls the algorithm's ``train`` and keeps its checkpoint state in
  memory; calling it again continues from that state (``resume_state``), the step count adding
  up as SB3's ``learn(n, reset_num_timesteps=False)`` does;
- :meth:`DeepAgent.save` writes the run folder ``bellmanrl train`` writes (``config.toml``,
  ``episodes.csv``, ``scalars.jsonl``, ``checkpoint.pt``), so ``bellmanrl evaluate PATH`` reads
  it; :meth:`DeepAgent.load` opens one, weights-only (:func:`bellmanrl.deep.run.load_run`);
- :meth:`DeepAgent.evaluate` returns the record ``bellmanrl evaluate --json`` prints, its
  ``exact`` entry included where the environment carries a model;
- ``seeds=K`` (or a list) trains K seeds together as ``bellmanrl train --seeds`` does: the agent
  holds one single-seed agent per seed (``agent.agents``, ``agent.seed_agent(s)``), evaluates to
  per-seed records plus the mean over seeds with its interval, and saves a parent folder.

The environment is an id (through :func:`bellmanrl.envs.make`, the one door), a
``gymnasium.Env`` instance or a zero-argument callable returning one. An instance or a
callable trains through the algorithm's ``env_fn``; the run records the environment's
registered id when it has one (so the saved folder evaluates from the CLI), else its class
name, and :meth:`DeepAgent.load` then needs ``env=``.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any, Callable, ClassVar

import numpy as np

from bellmanrl.agents.naming import agent_class
from bellmanrl.errors import ConfigError, SpaceError, unknown_fields_error


def _resolve_env(env: Any, n_envs: int) -> tuple[str, Callable | None, dict[str, Any]]:
    """``(env_id, env_fn, env_kwargs)`` for an id, an instance or a factory.

    An id gives ``(id, None, {})`` (the id is resolved when the Config is built). An instance
    gives ``lambda: env`` when one environment is stepped, and copies built from its registered
    spec for ``n_envs > 1`` (refused in one line when it has none); a factory is used as it is.
    What is recorded of the environment is :func:`~bellmanrl.agents.common.recorded_env`'s.
    """
    from bellmanrl.agents.common import recorded_env
    from bellmanrl.envs import make

    if isinstance(env, str):
        return env, None, {}
    if not callable(env) and not (hasattr(env, "step") and hasattr(env, "reset")):
        raise ConfigError(f"env must be an environment id, a gymnasium.Env or a callable that makes one, "
                          f"got {type(env).__name__}")
    is_instance = hasattr(env, "step") and hasattr(env, "reset") and not isinstance(env, type)
    sample = make(env)  # a factory's first environment, or the instance itself
    spec = getattr(sample, "spec", None)
    env_id, _, kwargs = recorded_env(sample)
    if not is_instance:
        sample.close()
        return env_id, env, kwargs
    if n_envs == 1:
        return env_id, lambda: env, kwargs
    if spec is None or not spec.id:
        raise ConfigError(f"n_envs={n_envs} needs copies of the environment, and this {type(env).__name__} instance "
                          f"has no registered spec to build them from; pass a callable that makes one "
                          f"(e.g. lambda: {type(env).__name__}()) or n_envs=1")
    copy_kwargs = dict(spec.kwargs or {})
    if spec.max_episode_steps is not None:
        copy_kwargs["max_episode_steps"] = spec.max_episode_steps
    return env_id, lambda: make(spec.id, **copy_kwargs), kwargs


def _is_single(obs: Any, space) -> bool:
    """Whether ``obs`` is one observation of ``space`` (else a batch of them along axis 0)."""
    from gymnasium import spaces

    if isinstance(space, (spaces.Dict, spaces.Tuple)):
        return isinstance(obs, (dict, tuple))
    shape = tuple(space.shape or ())
    arr = np.asarray(obs)
    if arr.shape == shape:
        return True
    if arr.ndim == len(shape) + 1 and arr.shape[1:] == shape:
        return False
    raise SpaceError(f"observation of shape {arr.shape} fits neither {space} (one observation) nor a batch "
                     f"of them (n, {', '.join(map(str, shape))})")


class DeepAgent:
    """One deep algorithm of :mod:`bellmanrl.deep` behind an SB3-shaped interface.

    Parameters
    ----------
    env : str, gymnasium.Env or callable
        The environment: an id the one door resolves (``"CartPole-v1"``, ``"mymod:MyEnv-v0"``),
        an instance, or a zero-argument callable returning one.
    preset : {"zoo", "tuned"}, optional
        Hyperparameter table of the registry (None: the tuned one where it exists for the id).
    seed : int
        The one seed of the run.
    run_dir : path, optional
        Write the run folder there while learning (logs, TensorBoard, checkpoints), as
        ``bellmanrl train --run-dir`` does; None keeps everything in memory until :meth:`save`.
    seeds : int or list of int, optional
        Train several seeds together, as ``bellmanrl train --seeds`` does: ``K`` (seeds
        ``seed .. seed+K-1``) or a list. The agent then holds one single-seed agent per seed in
        :attr:`agents` (:meth:`seed_agent` picks one); :meth:`learn` trains them all through
        :func:`bellmanrl.deep.seeds.train_many` (batched where the algorithm has ``train_seeds``),
        :meth:`evaluate` reports every seed and the mean over seeds with a t 95% interval,
        :meth:`save` writes a parent folder of ``seed-S/`` runs, and :meth:`predict` asks which
        seed should act (a mean of K policies is no policy any seed learned).
    workers : "auto" or int
        Worker processes for several seeds (:func:`bellmanrl.deep.seeds.resolve_workers`).
    **hyperparameters
        Fields of the algorithm's Config (``learning_rate=3e-4``, ``n_envs=4``,
        ``env_kwargs={...}``, ``gym_packages=[...]``).
    """

    #: The registry name of the algorithm (``bellmanrl.deep.registry.ALGORITHMS``).
    algo: ClassVar[str] = ""

    def __init__(self, env: Any, preset: str | None = None, seed: int = 0, run_dir: str | Path | None = None,
                 seeds: int | list[int] | None = None, workers: int | str = "auto", **hyperparameters: Any):
        from bellmanrl.deep.registry import get_algorithm, resolve_config

        module = get_algorithm(self.algo)
        known = {f.name for f in dataclasses.fields(module.Config)} - {"env_id", "seed"}
        renamed = set(getattr(module.Config, "RENAMED_FIELDS", {}))  # old names: read with a DeprecationWarning
        if set(hyperparameters) - known - renamed:
            raise unknown_fields_error(set(hyperparameters) - known - renamed, known, module.NAME)
        n_envs = int(hyperparameters.get("n_envs", _field_default(module.Config, "n_envs")))
        env_id, self._env_fn, spec_kwargs = _resolve_env(env, n_envs)
        if self._env_fn is None:
            from bellmanrl.envs.resolve import canonical_id

            env_id = canonical_id(env_id, tuple(hyperparameters.get("gym_packages", ()) or ()))
        overrides = {**hyperparameters, "seed": seed}
        if spec_kwargs and "env_kwargs" not in hyperparameters:
            overrides["env_kwargs"] = spec_kwargs
        self.module, self.config = resolve_config(self.algo, env_id, preset=preset, overrides=overrides)
        if n_envs != self.config.n_envs and self._env_fn is not None:  # a preset changed n_envs
            self._env_fn = _resolve_env(env, self.config.n_envs)[1]
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.state: dict | None = None
        self.num_timesteps = 0
        self.episode_returns: list[float] = []
        self.episode_lengths: list[int] = []
        self.episode_steps: list[int] = []
        self.scalars: list[dict] = []
        self._act: Callable | None = None
        self._obs: tuple | None = None
        self.seeds: list[int] = [int(self.config.seed)]
        self.agents: list[DeepAgent] = []
        self.workers = workers
        if seeds is not None:
            from bellmanrl.deep.seeds import parse_seeds, seed_dir

            self.seeds = parse_seeds(",".join(map(str, seeds)) if isinstance(seeds, (list, tuple)) else seeds, seed)
            for s in self.seeds:
                agent = type(self).__new__(type(self))
                agent.__dict__.update(self.__dict__)
                agent.config = dataclasses.replace(self.config, seed=s)
                agent.seeds, agent.agents = [s], []
                agent.run_dir = seed_dir(self.run_dir, s) if self.run_dir is not None else None
                agent.episode_returns, agent.episode_lengths, agent.episode_steps, agent.scalars = [], [], [], []
                self.agents.append(agent)

    def __repr__(self) -> str:
        more = f", seeds={self.seeds}" if self.agents else ""
        return f"{type(self).__name__}({self.config.env_id!r}, num_timesteps={self.num_timesteps}{more})"

    def seed_agent(self, seed: int) -> "DeepAgent":
        """The single-seed agent of ``seed`` (an agent of one seed is its own)."""
        if not self.agents:
            if int(seed) != self.config.seed:
                raise ConfigError(f"this agent has seed {self.config.seed} only, not {seed}")
            return self
        for a in self.agents:
            if a.config.seed == int(seed):
                return a
        raise ConfigError(f"this agent has seeds {self.seeds}, not {seed}")

    # ------------------------------------------------------------------ learning

    def learn(self, total_timesteps: int, progress_bar: bool = False) -> "DeepAgent":
        """Train for ``total_timesteps`` more environment steps; return the agent.

        A second call continues from the state the first left (network, optimizer, RNGs,
        DQN's replay buffer), like SB3's ``learn(n, reset_num_timesteps=False)``: the step
        count adds up, and annealed schedules run over the new total.
        """
        if int(total_timesteps) < 1:
            raise ConfigError(f"total_timesteps must be >= 1, got {total_timesteps}")
        if self.agents:
            return self._learn_seeds(int(total_timesteps), progress_bar)
        config, run, resume = self._prepare(int(total_timesteps))
        result = self.module.train(config, run, resume_state=resume, progress=progress_bar, env_fn=self._env_fn)
        self._absorb(config, result)
        return self

    def _prepare(self, total_timesteps: int) -> tuple[Any, Any, dict | None]:
        """``(config, run, resume_state)`` of the next :meth:`learn` of this one seed."""
        from bellmanrl.deep.run import CHECKPOINT_NAME, Run, load_checkpoint

        config = dataclasses.replace(self.config, total_timesteps=self.num_timesteps + int(total_timesteps))
        resume = self.state
        if self.run_dir is None:
            # in memory: keep DQN's replay buffer in the state, so continuing learns exactly on
            run = Run(None, algo=self.module.NAME, config=config, save_replay=True)
        elif self.state is None:
            run = Run(self.run_dir, algo=self.module.NAME, config=config)
        else:
            resume = load_checkpoint(self.run_dir / CHECKPOINT_NAME)
            run = Run(self.run_dir, algo=self.module.NAME, config=config, _resume_from=resume)
        return config, run, resume

    def _absorb(self, config, result) -> None:
        """Take a finished :meth:`learn` of this seed: its episodes, statistics and final state."""
        from bellmanrl.deep.run import CHECKPOINT_NAME, load_checkpoint

        state = result.state
        if state is None and result.stop_reason == "done" and self.run_dir is not None:
            state = load_checkpoint(self.run_dir / CHECKPOINT_NAME)  # trained in a worker process
        if state is None:  # stopped on a non-finite loss
            raise ConfigError(f"training stopped: {result.stop_reason}; the agent keeps its state from before "
                              f"this learn() call (step {self.num_timesteps})")
        self.config = config
        if self.run_dir is not None:  # a resumed run folder reloads its logs: the result holds the whole run
            self.episode_returns, self.episode_lengths, self.episode_steps, self.scalars = [], [], [], []
        self.episode_returns += result.episode_returns.tolist()
        self.episode_lengths += result.episode_lengths.tolist()
        self.episode_steps += result.episode_steps.tolist()
        self.scalars += list(result.scalars)
        self.state = {**state, "step": int(result.steps)}
        self.num_timesteps = int(result.steps)
        self._act = None

    def _learn_seeds(self, total_timesteps: int, progress_bar: bool) -> "DeepAgent":
        """:meth:`learn` of every seed together; a seed that stopped on a non-finite loss keeps its old state."""
        from bellmanrl.deep.seeds import train_many, write_manifest

        prepared = [a._prepare(total_timesteps) for a in self.agents]
        if self.run_dir is not None:
            write_manifest(self.run_dir, self.module.NAME, self.seeds, prepared[0][0])
        results = train_many(self.module, [p[0] for p in prepared], [p[1] for p in prepared],
                             resume_states=[p[2] for p in prepared], progress=progress_bar,
                             env_fn=self._env_fn, workers=self.workers)
        stopped = []
        for agent, (config, _, _), result in zip(self.agents, prepared, results):
            try:
                agent._absorb(config, result)
            except ConfigError:
                stopped.append(f"seed {agent.config.seed} ({result.stop_reason})")
        first = self.agents[0]
        self.config = dataclasses.replace(first.config, seed=self.seeds[0])
        self.num_timesteps = max(a.num_timesteps for a in self.agents)
        self.state = first.state
        if stopped:
            raise ConfigError(f"training stopped for {'; '.join(stopped)}; those seeds keep their state from before "
                              f"this learn() call, the others learned")
        return self

    # ------------------------------------------------------------------ acting

    def _policy(self) -> Callable[[np.ndarray, bool], np.ndarray]:
        if self.state is None:
            raise ConfigError(f"this {type(self).__name__} has not learned yet: call learn() or load() first")
        if self._act is None:
            self._act = self.module.make_policy(self.state, self.config)
        return self._act

    def _observations(self) -> tuple[Any, Callable[[Any], Any]]:
        """The environment's own observation space, and the preparation training applied to its
        observations (:func:`~bellmanrl.deep.envs.prepare_observations`: one-hot, flattened)."""
        if self._obs is None:
            from bellmanrl.deep.envs import prepare_observations
            from bellmanrl.envs import make

            from bellmanrl.deep.envs import make_env
            from bellmanrl.envs.atari import is_atari_id

            c = self.config
            if self._env_fn is not None:
                raw = make(self._env_fn)
            elif is_atari_id(c.env_id):  # an Atari agent sees the preprocessed (4, 84, 84) stacks
                raw = make_env(c.env_id, env_kwargs=c.env_kwargs, gym_packages=c.gym_packages)
            else:
                raw = make(c.env_id, gym_packages=c.gym_packages, **c.env_kwargs)
            prepared = prepare_observations(raw)
            self._obs = (raw.observation_space, (lambda o: o) if prepared is raw else prepared.observation)
            if self._env_fn is None:
                raw.close()
        return self._obs

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[Any, None]:
        """``(action, None)`` for one observation, or ``(actions, None)`` for a batch of them.

        One observation gives one action: an ``int`` for a ``Discrete`` action space, a float
        array for a ``Box``. Observations are prepared as in training (a ``Discrete`` state index
        one-hot encoded, ``Dict``/``Tuple`` flattened). ``state`` and ``episode_start`` are
        accepted for SB3's signature (no recurrent policies here); the second item is None.
        """
        if len(self.agents) > 1:
            raise ConfigError(f"this agent holds {len(self.agents)} seeds; pick the one that acts: "
                              f"agent.seed_agent({self.seeds[0]}).predict(obs)")
        act = self._policy()
        raw_space, prepare = self._observations()
        single = _is_single(observation, raw_space)
        items = [observation] if single else list(observation)
        batch = np.stack([np.asarray(prepare(o)) for o in items])
        actions = np.asarray(act(batch, deterministic))
        if not single:
            return actions, None
        a = actions[0]
        return (int(a) if np.ndim(a) == 0 else np.asarray(a, dtype=np.float32)), None

    def evaluate(self, episodes: int = 20, deterministic: bool = True, seed: int | None = None) -> dict:
        """The record ``bellmanrl evaluate --json`` prints: mean, std, ci95, returns, lengths,
        and ``exact`` (the greedy policy's exact value vs the optimum) where there is a model.

        Episodes are seeded ``config.seed + 10_000`` onward, as the CLI's are. With several seeds:
        ``per_seed`` (each seed's record, with its ``seed``), ``seeds``, and ``mean`` / ``ci95`` the
        mean over the seeds' means with a t 95% interval, as ``bellmanrl evaluate PARENT`` reports.
        """
        from bellmanrl.deep.evaluation import evaluate_state

        if self.agents:
            from bellmanrl.stats import t_interval

            per_seed = [{**a.evaluate(episodes, deterministic, seed), "seed": a.config.seed} for a in self.agents]
            iv = t_interval([o["mean"] for o in per_seed])
            return {"algo": self.module.NAME, "env_id": self.config.env_id, "seeds": list(self.seeds),
                    "episodes": episodes, "deterministic": deterministic, "mean": iv.mean, "ci95": [iv.low, iv.high],
                    "interval": iv.describe(), "per_seed": per_seed}
        self._policy()
        return evaluate_state(self.module, self.config, self.state, episodes, deterministic, seed,
                              env_fn=self._env_fn)

    # ------------------------------------------------------------------ files

    def save(self, path: str | Path) -> Path:
        """Write the agent as a run folder at ``path`` (the folder ``bellmanrl train`` writes).

        ``bellmanrl evaluate PATH`` reads it. An existing run folder at ``path`` is replaced;
        any other non-empty folder is refused.
        """
        from bellmanrl.deep.run import CHECKPOINT_NAME, CONFIG_NAME, Run, read_run_config

        if self.state is None:
            raise ConfigError(f"this {type(self).__name__} has not learned yet: nothing to save")
        path = Path(path)
        if self.agents:  # a parent folder: the manifest and one seed-S/ run per seed
            from bellmanrl.deep.seeds import is_parent, seed_dir, write_manifest

            if path.exists() and any(path.iterdir()) and not is_parent(path):
                raise ConfigError(f"{path} holds files that are not a bellmanrl folder of seeds; save into a new folder")
            if self.run_dir is not None and path.resolve() == self.run_dir.resolve():
                return path
            for a in self.agents:
                a.save(seed_dir(path, a.config.seed))
            write_manifest(path, self.module.NAME, self.seeds, self.agents[0].config)
            return path
        if self.run_dir is not None and path.resolve() == self.run_dir.resolve():
            return path  # learn() keeps that folder up to date
        if path.exists():
            if not path.is_dir():
                raise ConfigError(f"{path} exists and is not a folder")
            if any(path.iterdir()):
                is_run = (path / CHECKPOINT_NAME).is_file() and (path / CONFIG_NAME).is_file() \
                    and read_run_config(path).get("format") == "bellmanrl-run"
                if not is_run:
                    raise ConfigError(f"{path} holds files that are not a bellmanrl run; save into a new folder")
                shutil.rmtree(path)
        run = Run(path, algo=self.module.NAME, config=self.config, tensorboard=False, checkpoint_every=0)
        run.start(self.config.total_timesteps)
        for step, ret, length in zip(self.episode_steps, self.episode_returns, self.episode_lengths):
            run.log_episode(step, ret, length)
        for row in self.scalars:
            run.log_scalars(int(row["step"]), {k: v for k, v in row.items() if k != "step"})
        state = {k: v for k, v in self.state.items() if k != "replay"}  # a saved run keeps no replay, as the CLI's
        run.checkpoint(self.num_timesteps, state)
        run.close()
        return path

    @classmethod
    def load(cls, path: str | Path, env: Any = None) -> "DeepAgent":
        """An agent from a run folder (``save``'s or ``bellmanrl train``'s), loaded weights-only.

        ``env`` (an id, instance or callable) replaces the environment the run records; it is
        needed when that was an unregistered instance or callable.
        """
        from bellmanrl.deep.registry import get_algorithm
        from bellmanrl.deep.run import SCALARS_NAME, load_run, read_episodes

        from bellmanrl.deep.seeds import is_parent, read_manifest, seed_dir

        if is_parent(path):  # a folder of seeds: one agent holding a single-seed agent per seed
            seeds = read_manifest(path)["seeds"]
            agents = [cls.load(seed_dir(path, s), env=env) for s in seeds]
            agent = cls.__new__(type(agents[0]))
            agent.__dict__.update(agents[0].__dict__)
            agent.seeds, agent.agents, agent.workers = list(seeds), agents, "auto"
            agent.num_timesteps = max(a.num_timesteps for a in agents)
            return agent
        module, config, state = load_run(path)
        if cls.algo and module.NAME != get_algorithm(cls.algo).NAME:
            raise ConfigError(f"{path} holds a {module.NAME} run; load it with the agent of that algorithm")
        agent = cls.__new__(cls if cls.algo else _agent_class(module.NAME))
        agent.module, agent.config = module, config
        agent._env_fn = None
        if env is not None:
            env_id, agent._env_fn, _ = _resolve_env(env, config.n_envs)
            if agent._env_fn is None:
                from bellmanrl.envs.resolve import canonical_id

                agent.config = dataclasses.replace(config, env_id=canonical_id(env_id, config.gym_packages))
        agent.run_dir = None
        agent.state = dict(state)
        agent.num_timesteps = int(state["step"])
        episodes = read_episodes(path)
        agent.episode_returns = episodes["return"].tolist()
        agent.episode_lengths = episodes["length"].tolist()
        agent.episode_steps = episodes["step"].tolist()
        scalars_file = Path(path) / SCALARS_NAME
        agent.scalars = [json.loads(line) for line in scalars_file.read_text(encoding="utf-8").splitlines()
                         if line.strip()] if scalars_file.is_file() else []
        agent._act = None
        agent._obs = None
        agent.seeds, agent.agents, agent.workers = [int(config.seed)], [], "auto"
        return agent


def _field_default(config_cls: type, name: str) -> Any:
    for f in dataclasses.fields(config_cls):
        if f.name == name:
            return f.default
    raise ConfigError(f"{config_cls.__module__}.Config has no field {name}")


def _agent_class(name: str) -> type:
    return {cls.algo: cls for cls in (DQN, C51, QRDQN, Rainbow, PPO, A2C, REINFORCE, ActorCritic)}[name]


# One class per algorithm, so that ``DQN("CartPole-v1")`` reads as in Stable-Baselines3; only the
# algorithm and the docstring differ.
DQN = agent_class(DeepAgent, "DQN", "dqn",
                  "Deep Q-network (Mnih et al. 2015), with double, dueling, n-step and prioritized options "
                  "(:mod:`bellmanrl.deep.dqn`; hyperparameters named as SB3's ``DQN``).")
C51 = agent_class(DeepAgent, "C51", "c51",
                  "Categorical distributional DQN (Bellemare et al. 2017) (:mod:`bellmanrl.deep.c51`).")
QRDQN = agent_class(DeepAgent, "QRDQN", "qrdqn", "Quantile-regression DQN (Dabney et al. 2018), as sb3-contrib's "
                    "``QRDQN`` (:mod:`bellmanrl.deep.qrdqn`).")
Rainbow = agent_class(DeepAgent, "Rainbow", "rainbow", "Rainbow (Hessel et al. 2018): C51 with double, dueling, n-step, "
                      "PER and noisy nets, each switchable (:mod:`bellmanrl.deep.rainbow`).")
PPO = agent_class(DeepAgent, "PPO", "ppo",
                  "Proximal policy optimization with the clipped surrogate (:mod:`bellmanrl.deep.ppo`).")
A2C = agent_class(DeepAgent, "A2C", "a2c", "Advantage actor-critic, synchronous n-step (:mod:`bellmanrl.deep.a2c`).")
REINFORCE = agent_class(DeepAgent, "REINFORCE", "reinforce",
                        "Monte Carlo policy gradient with an optional baseline (:mod:`bellmanrl.deep.reinforce`).")
ActorCritic = agent_class(DeepAgent, "ActorCritic", "actor-critic",
                          "One-step actor-critic, TD(0) critic (:mod:`bellmanrl.deep.actor_critic`).")
