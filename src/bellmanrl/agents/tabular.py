"""Tabular agents driven from Python: ``QLearning(env).learn(episodes).predict(obs)``.

Each agent holds one Q table and calls :func:`bellmanrl.tabular.learn` (the compiled fast path
where the environment samples an exact model, the generic loop otherwise). A second
:meth:`TabularAgent.learn` starts from the table the first left (``learn(..., initial=Q)``)
with a fresh random stream (seeded from the seed and the episodes done). Exploration and
step-size schedules count the episodes of each call from zero: a decaying epsilon starts
again at ``epsilon`` on each call.

:meth:`TabularAgent.save` writes a folder with ``q_table-HASH.npz`` (the table, the return and
length of every episode) and ``agent.toml`` (algorithm, environment, config, and the table's
file name and SHA-256); :meth:`TabularAgent.load` reads it back (plain arrays, no pickle).
Saving over an earlier agent never loses it: the new table goes to a new file, then
``agent.toml`` is replaced atomically (the one moment the folder switches to the new agent),
then the old table is removed, so a save killed at any point leaves the old agent or the new
one, whole. A folder written before this scheme (``q_table.npz``) still loads. :meth:`TabularAgent.evaluate`
returns the record the deep agents' ``evaluate`` does: mean, std, ci95 of the greedy policy's
returns, and ``exact`` (its exact start value beside the optimum's) where the environment
carries a model.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import tomllib
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from bellmanrl.agents.naming import agent_class
from bellmanrl.atomicfiles import atomic_write_bytes, clean_stale_temporaries
from bellmanrl.errors import CheckpointError, ConfigError, SpaceError, unknown_fields_error

AGENT_FORMAT = "bellmanrl-tabular-agent"
TABLE_NAME = "q_table.npz"  # the table of a folder saved before tables were named by their hash
AGENT_NAME = "agent.toml"


def _env_label(env: Any) -> tuple[str, bool, dict[str, Any]]:
    """``(what to record for env, whether the one door rebuilds it by that id, its kwargs)``."""
    from bellmanrl.agents.common import recorded_env
    from bellmanrl.mdp.model import TabularMDP

    if isinstance(env, str):
        return env, True, {}
    if isinstance(env, TabularMDP):
        return env.name or "TabularMDP", False, {}
    built = _build(env)
    try:
        return recorded_env(built)
    finally:
        if built is not env:
            built.close()


def _build(env: Any, env_kwargs: dict | None = None, gym_packages=()):
    """The environment ``env`` names: through the one door, or a model's own :class:`TabularEnv`."""
    from bellmanrl.envs import make
    from bellmanrl.mdp.model import TabularMDP

    if isinstance(env, TabularMDP):
        from bellmanrl.envs.tabular_env import TabularEnv

        return TabularEnv(env)
    if isinstance(env, str):
        from bellmanrl.envs import is_file_name, make_mdp

        if is_file_name(env):  # a model file: episodes are sampled from its model
            from bellmanrl.envs.tabular_env import TabularEnv

            return TabularEnv(make_mdp(env))
        return make(env, gym_packages=gym_packages, **(env_kwargs or {}))
    return make(env)


class TabularAgent:
    """One control algorithm of :mod:`bellmanrl.tabular` behind an SB3-shaped interface.

    Parameters
    ----------
    env : str, gymnasium.Env, callable or TabularMDP
        An id the one door resolves (``"Taxi-v4"``, ``"bellmanrl/FrozenLake-v0"``), an instance
        with ``Discrete`` actions, a zero-argument callable returning one, or a model (its
        episodes are sampled from it).
    seed : int
        The seed of the first :meth:`learn`; later calls derive theirs from it.
    env_kwargs : dict, optional
        The environment's keyword arguments when ``env`` is an id.
    gym_packages : list of str, optional
        Modules imported first (they register ``env``).
    **hyperparameters
        Fields of :class:`~bellmanrl.tabular.TabularConfig` (``alpha``, ``epsilon``, ``gamma``,
        ``epsilon_decay`` ...); ``episodes`` is :meth:`learn`'s argument.
    """

    #: The name of the algorithm in :data:`bellmanrl.tabular.ALGORITHM_SPECS`.
    algo: ClassVar[str] = ""

    def __init__(self, env: Any, seed: int = 0, env_kwargs: dict | None = None, gym_packages=(),
                 **hyperparameters: Any):
        from bellmanrl.tabular import TabularConfig, algorithm_spec

        algorithm_spec(self.algo)
        known = {f.name for f in dataclasses.fields(TabularConfig)} - {"episodes", "seed"}
        if set(hyperparameters) - known:
            raise unknown_fields_error(set(hyperparameters) - known, known, self.algo)
        self.config = TabularConfig(seed=int(seed), **hyperparameters)
        self.env = env
        self.env_kwargs = dict(env_kwargs or {})
        self.gym_packages = tuple(gym_packages or ())
        self.Q: np.ndarray | None = None
        self.states: list[Any] | None = None
        self.episodes_done = 0
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self.result = None
        self._key = None
        self._rows: dict | None = None  # row of each state key, for predict
        self._rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7919]))

    def __repr__(self) -> str:
        env = self.env if isinstance(self.env, str) else type(self.env).__name__
        return f"{type(self).__name__}({env!r}, episodes_done={self.episodes_done})"

    # ------------------------------------------------------------------ learning

    def learn(self, episodes: int) -> "TabularAgent":
        """Learn for ``episodes`` more episodes, from the current Q table; return the agent.

        ``self.result`` is the :class:`~bellmanrl.tabular.LearnResult` of this call (its
        ``final_greedy_value`` and ``optimal_start_value`` where a model exists).
        """
        from bellmanrl.tabular import learn

        if int(episodes) < 1:
            raise ConfigError(f"episodes must be at least 1, got {episodes}")
        if self.Q is not None and self.states != list(range(len(self.states))):
            raise SpaceError("continuing from a table needs Discrete observations (the table's rows are state "
                             "indices); this environment's observations are keyed as they come")
        seed = self.config.seed if self.episodes_done == 0 else \
            int(np.random.SeedSequence([self.config.seed, self.episodes_done]).generate_state(1)[0])
        config = self.config.replace(episodes=int(episodes))
        res = learn(self.algo, self.env, config, seeds=[seed], env_kwargs=self.env_kwargs or None,
                    gym_packages=self.gym_packages or None, initial=self.Q)
        self.result = res
        self.Q, self.states, self._rows = np.asarray(res.Q, dtype=np.float64), list(res.states), None
        self.returns += res.returns[0].tolist()
        self.lengths += res.lengths[0].tolist()
        self.episodes_done += int(episodes)
        return self

    @property
    def policy(self) -> np.ndarray:
        """The greedy policy of the Q table (lowest action index on ties), one action per row."""
        from bellmanrl.tabular.exact import greedy_policy

        self._table()
        return greedy_policy(self.Q)

    # ------------------------------------------------------------------ acting

    def _table(self) -> np.ndarray:
        if self.Q is None:
            raise ConfigError(f"this {type(self).__name__} has not learned yet: call learn() or load() first")
        return self.Q

    def _make_env(self):
        return _build(self.env, self.env_kwargs, self.gym_packages)

    def _key_fn(self):
        """How an observation becomes a row key (as learning keyed it), and the space."""
        if self._key is None:
            from bellmanrl.tabular.generic import observation_key_fn

            env = self._make_env()
            space = env.observation_space
            if env is not self.env:
                env.close()
            self._key = (observation_key_fn(space)[0], space)
        return self._key

    def _row_actions(self, keys: list[Any], deterministic: bool) -> np.ndarray:
        Q = self._table()
        if self._rows is None or len(self._rows) != len(self.states):
            self._rows = {k: i for i, k in enumerate(self.states)}
        rows = self._rows
        out = np.empty(len(keys), dtype=np.int64)
        for j, k in enumerate(keys):
            i = rows.get(k)
            if i is None:  # a state never visited: every action is as good as any other
                out[j] = int(self._rng.integers(Q.shape[1])) if not deterministic else 0
                continue
            if not deterministic and self._rng.random() < self.config.epsilon:
                out[j] = int(self._rng.integers(Q.shape[1]))
            else:
                out[j] = int(np.argmax(Q[i]))
        return out

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[Any, None]:
        """``(action, None)``: the greedy action (an ``int``) of one observation, or an array of
        them for a batch. ``deterministic=False`` acts epsilon-greedily with ``config.epsilon``;
        an unvisited state gets action 0 (or a uniform one when not deterministic)."""
        key, space = self._key_fn()
        from gymnasium import spaces

        if isinstance(space, spaces.Discrete):
            single = np.ndim(observation) == 0
        elif isinstance(space, spaces.Tuple):
            single = isinstance(observation, tuple)
        else:
            single = np.asarray(observation).shape == tuple(space.shape)
        items = [observation] if single else list(observation)
        actions = self._row_actions([key(o) for o in items], deterministic)
        return (int(actions[0]) if single else actions), None

    def evaluate(self, episodes: int = 20, deterministic: bool = True, seed: int | None = None) -> dict:
        """Mean, std (population), ci95 of the mean, returns and lengths of ``episodes``
        greedy episodes (seeded ``seed + 10_000`` onward, as deep agents' are), and ``exact``:
        the greedy policy's exact start value beside the optimum's, where there is a model."""
        from bellmanrl.agents.common import recorded_env
        from bellmanrl.deep.evaluation import run_episodes, summarize_returns
        from bellmanrl.envs import model_of
        from bellmanrl.mdp.model import TabularMDP
        from bellmanrl.tabular.config import DEFAULT_MAX_STEPS
        from bellmanrl.tabular.exact import compare_with_optimum

        if episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {episodes}")
        self._table()
        key, _ = self._key_fn()
        seed = self.config.seed + 10_000 if seed is None else int(seed)
        env = self._make_env()
        found = model_of(env)
        env_id = _env_label(self.env)[0] if isinstance(self.env, (str, TabularMDP)) else recorded_env(env)[0]
        has_limit = getattr(getattr(env, "spec", None), "max_episode_steps", None) is not None
        cap = self.config.max_steps or (None if has_limit else DEFAULT_MAX_STEPS)

        def act(batch, det):
            return self._row_actions([key(o) for o in batch], det)

        rets, lens = run_episodes(act, "", episodes, seed, deterministic, env_fn=lambda: env, max_steps=cap,
                                  prepare=False)
        out = summarize_returns(rets)
        out.update(algo=self.algo, env_id=env_id, episodes_done=self.episodes_done,
                   deterministic=deterministic, lengths=lens, seed=seed)
        if found is not None and len(self.states) == found.mdp.n_states:
            out["exact"] = compare_with_optimum(found.mdp, self.policy, self.config.gamma)
        return out

    # ------------------------------------------------------------------ files

    def save(self, path: str | Path) -> Path:
        """Write the table (``q_table-HASH.npz``) and ``agent.toml`` into the folder ``path`` (created), atomically."""
        import tomli_w

        self._table()
        label, resolvable, spec_kwargs = _env_label(self.env)
        if any(not isinstance(s, (int, np.integer)) for s in self.states):
            raise SpaceError("saving needs Discrete observations (the table's rows are state indices)")
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        clean_stale_temporaries(path)  # left by a save that was killed
        buf = io.BytesIO()
        np.savez(buf, Q=self.Q, returns=np.asarray(self.returns), lengths=np.asarray(self.lengths, dtype=np.int64))
        table = buf.getvalue()
        digest = hashlib.sha256(table).hexdigest()
        table_name = f"q_table-{digest[:16]}.npz"
        atomic_write_bytes(path / table_name, table)
        config = {k: v for k, v in self.config.to_dict().items() if v is not None}
        data = {"format": AGENT_FORMAT, "algo": self.algo, "env": label, "env_is_id": resolvable,
                "env_kwargs": self.env_kwargs or spec_kwargs, "gym_packages": list(self.gym_packages),
                "episodes_done": self.episodes_done, "config": config,
                "table": table_name, "table_sha256": digest}
        atomic_write_bytes(path / AGENT_NAME, tomli_w.dumps(data).encode("utf-8"))  # the switch to the new agent
        for old in [path / TABLE_NAME, *path.glob("q_table-*.npz")]:
            if old.name != table_name and old.is_file():
                old.unlink()
        return path

    @classmethod
    def from_result(cls, result, env: Any, env_kwargs: dict | None = None, gym_packages=()) -> "TabularAgent":
        """The agent a :func:`bellmanrl.tabular.learn` run amounts to (its mean table over seeds;
        the first seed's episodes), e.g. to :meth:`save` what ``bellmanrl learn --save`` learned."""
        by_name = {c.algo: c for c in (QLearning, SARSA, ExpectedSARSA, DoubleQLearning, MonteCarloControl)}
        if result.Q is None or result.algo not in by_name:
            raise ConfigError(f"{result.algo} learns no Q table an agent can act from (control algorithms: "
                              f"{', '.join(by_name)})")
        klass = by_name[result.algo] if not cls.algo else cls
        agent = klass(env, seed=result.config.seed, env_kwargs=env_kwargs, gym_packages=gym_packages)
        agent.config = result.config
        agent.result = result
        agent.Q, agent.states = np.asarray(result.Q, dtype=np.float64), list(result.states)
        agent.returns, agent.lengths = result.returns[0].tolist(), result.lengths[0].tolist()
        agent.episodes_done = int(result.config.episodes)
        return agent

    @classmethod
    def load(cls, path: str | Path, env: Any = None) -> "TabularAgent":
        """The agent :meth:`save` wrote; ``env`` replaces the recorded environment (needed when
        that was an unregistered instance or callable)."""
        from bellmanrl.tabular import TabularConfig

        path = Path(path)
        try:
            data = tomllib.loads((path / AGENT_NAME).read_text(encoding="utf-8"))
            table_name = data.get("table", TABLE_NAME)
            if not isinstance(table_name, str) or Path(table_name).name != table_name:
                raise ValueError(f"table = {table_name!r} is not a file name in the folder")
            table = (path / table_name).read_bytes()
            if "table_sha256" in data and hashlib.sha256(table).hexdigest() != data["table_sha256"]:
                raise ValueError(f"{table_name} does not match the SHA-256 recorded in {AGENT_NAME} (damaged)")
            with np.load(io.BytesIO(table), allow_pickle=False) as arrays:
                Q, returns, lengths = arrays["Q"], arrays["returns"], arrays["lengths"]
        except (OSError, KeyError, ValueError, tomllib.TOMLDecodeError) as exc:
            raise CheckpointError(f"{path} is not a saved tabular agent ({type(exc).__name__}: {exc})") from exc
        if data.get("format") != AGENT_FORMAT:
            raise CheckpointError(f"{path / AGENT_NAME} is not a bellmanrl tabular agent")
        algo = data.get("algo")
        by_name = {c.algo: c for c in (QLearning, SARSA, ExpectedSARSA, DoubleQLearning, MonteCarloControl)}
        if algo not in by_name or (cls.algo and cls.algo != algo):
            raise CheckpointError(f"{path} holds a {algo} agent; load it with the class of that algorithm")
        if env is None and not data.get("env_is_id", False):
            raise ConfigError(f"{path} was learned on an unregistered environment {data['env']!r}; "
                              f"pass env= (an instance or a callable that makes one)")
        agent = by_name[algo].__new__(by_name[algo])
        TabularAgent.__init__(agent, env if env is not None else data["env"], seed=0,
                              env_kwargs=data.get("env_kwargs") if env is None else None,
                              gym_packages=data.get("gym_packages", ()))
        agent.config = TabularConfig.from_dict(data["config"])
        agent.Q, agent.states = np.asarray(Q, dtype=np.float64), list(range(Q.shape[0]))
        agent.returns, agent.lengths = returns.tolist(), lengths.tolist()
        agent.episodes_done = int(data.get("episodes_done", len(agent.returns)))
        agent._rng = np.random.default_rng(np.random.SeedSequence([agent.config.seed, 7919]))
        return agent


# One class per algorithm, so that ``QLearning("bellmanrl/FrozenLake-v0")`` reads as in Stable-Baselines3;
# only the algorithm and the docstring differ.
QLearning = agent_class(TabularAgent, "QLearning", "q-learning",
                        "Q-learning, off-policy TD control (:mod:`bellmanrl.tabular.q_learning`).")
SARSA = agent_class(TabularAgent, "SARSA", "sarsa", "SARSA, on-policy TD control (:mod:`bellmanrl.tabular.sarsa`).")
ExpectedSARSA = agent_class(TabularAgent, "ExpectedSARSA", "expected-sarsa", "Expected SARSA: TD control on the "
                            "expected next value (:mod:`bellmanrl.tabular.expected_sarsa`).")
DoubleQLearning = agent_class(TabularAgent, "DoubleQLearning", "double-q",
                              "Double Q-learning: two tables, no maximization bias (:mod:`bellmanrl.tabular.double_q`). "
                              "A continued :meth:`learn` starts both tables from the saved mean table.")
MonteCarloControl = agent_class(TabularAgent, "MonteCarloControl", "mc-control", "On-policy first-visit Monte Carlo "
                                "control, epsilon-soft (:mod:`bellmanrl.tabular.mc_control`).")
