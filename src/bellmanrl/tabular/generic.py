"""The generic execution path: a Python loop over any Gymnasium environment.

Works with any environment whose action space is ``Discrete`` and whose observations can be
made hashable (``Discrete`` integers, tuples, ``MultiDiscrete`` arrays, nested tuples of
those). The table grows as new observations appear. This is the path for environments
without an exact model (the predictive-maintenance environment, user environments); when
a model exists, :mod:`bellmanrl.tabular.kernels` runs the same algorithms compiled.

:class:`GenericRun` is the plumbing an algorithm's episode function calls: ``reset``,
``step`` (which keeps ``terminated`` and ``truncated`` apart and applies the config's time
limit), ``act`` (the exploration rule of :mod:`bellmanrl.tabular.exploration`), ``rate``
(the learning-rate schedule, counting visits), plus the table itself as lists of floats
(fast to index from Python). Random numbers come from one seeded
``numpy.random.Generator`` per run, drawn in blocks.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np

from bellmanrl.errors import PolicyError, SpaceError
from bellmanrl.tabular import exploration as ex
from bellmanrl.tabular.config import TabularConfig
from bellmanrl.tabular.schedules import schedule_value

_BLOCK = 4096


def observation_key_fn(space) -> tuple[Callable[[Any], Any], int | None]:
    """How to turn an observation into a hashable key, and the table size if it is known.

    Returns ``(key, n)``: for a ``Discrete`` space ``key`` gives the integer ``obs - start``
    and ``n`` its size; otherwise ``key`` makes tuples and ``n`` is None (the table grows).
    Continuous (``Box`` of floats) spaces raise :class:`SpaceError`.
    """
    from gymnasium import spaces

    if isinstance(space, spaces.Discrete):
        start = int(space.start)
        if start == 0:
            return int, int(space.n)
        return (lambda obs: int(obs) - start), int(space.n)
    if isinstance(space, (spaces.MultiDiscrete, spaces.MultiBinary)):
        return (lambda obs: tuple(np.asarray(obs).ravel().tolist())), None
    if isinstance(space, spaces.Tuple):
        for sub in space.spaces:
            observation_key_fn(sub)  # raises for a continuous component
        return _to_hashable, None
    if isinstance(space, spaces.Box):
        if np.issubdtype(space.dtype, np.integer):
            return (lambda obs: tuple(np.asarray(obs).ravel().tolist())), None
        raise SpaceError(
            f"observation space {space} is continuous; tabular learners need Discrete, MultiDiscrete or "
            "tuple observations (discretize it first, or use bellmanrl.deep)"
        )
    if isinstance(space, spaces.Dict):
        raise SpaceError(f"observation space {space} is a Dict; flatten it to a tuple for tabular learning")
    return _to_hashable, None


def _to_hashable(obs: Any) -> Any:
    if isinstance(obs, np.ndarray):
        return tuple(obs.ravel().tolist())
    if isinstance(obs, (tuple, list)):
        return tuple(_to_hashable(o) for o in obs)
    if isinstance(obs, np.generic):
        return obs.item()
    return obs


def check_action_space(space) -> int:
    """Number of actions of a ``Discrete`` action space (else :class:`SpaceError`)."""
    from gymnasium import spaces

    if not isinstance(space, spaces.Discrete):
        raise SpaceError(f"action space {space} is not Discrete; tabular learners need a finite set of actions")
    if int(space.start) != 0:
        raise SpaceError(f"action space {space} starts at {space.start}; tabular learners expect actions 0..n-1")
    return int(space.n)


class GenericRun:
    """One seed's learning run on a Gymnasium environment (state shared by the episode functions).

    Parameters
    ----------
    env : gymnasium.Env
        The environment (seeded through ``reset(seed=seed)`` on the first episode only).
    config : TabularConfig
        Hyperparameters.
    seed : int
        Seeds the environment and the generator that drives exploration.
    gamma : float
        Discount used by the updates.
    tables : int
        1, or 2 for Double Q-learning.
    policy : array or callable, optional
        For prediction: an ``(S,)`` action array or ``(S, A)`` distribution (Discrete
        observations), or ``policy(obs, rng) -> action``. None means uniform random.
    """

    def __init__(
        self,
        env,
        config: TabularConfig,
        seed: int,
        gamma: float,
        tables: int = 1,
        policy: Any = None,
        behaviour: Any = None,
        initial: Any = None,
    ) -> None:
        self.env = env
        self.config = config
        self.seed = int(seed)
        self.gamma = float(gamma)
        self.n_actions = check_action_space(env.action_space)
        self.key, self.n_known = observation_key_fn(env.observation_space)
        self.rng = np.random.default_rng(self.seed)
        self._buf = self.rng.random(_BLOCK)
        self._pos = 0
        A = self.n_actions
        init = float(config.q_init)
        n0 = self.n_known or 0
        self.index: dict[Any, int] = {}
        self.states: list[Any] = list(range(n0))
        self.Q: list[list[float]] = [[init] * A for _ in range(n0)]
        self.Q2: list[list[float]] | None = [[init] * A for _ in range(n0)] if tables == 2 else None
        self.N: list[list[int]] = [[0] * A for _ in range(n0)]
        self.V: list[float] = [init] * n0
        self.NV: list[int] = [0] * n0
        # weighted importance sampling's cumulative weights (off-policy Monte Carlo)
        self.C: list[float] = [0.0] * n0
        self.CQ: list[list[float]] = [[0.0] * A for _ in range(n0)]
        if initial is not None:
            self._load_initial(initial, tables)
        self.episode = 0
        self.global_step = 0
        self.steps_this_episode = 0
        self.return_this_episode = 0.0
        self.max_steps = config.max_steps
        self.explorer = config.exploration_strategy()
        self._expl_kind = self.explorer.kind
        self._expl_params = self.explorer.schedule.params().tolist()  # lists index faster than arrays
        self._expl_const = self._expl_params[1] if self._expl_params[0] == 0 else None
        self._expl_per_step = self.explorer.schedule.unit == "step"
        self._alpha_params = config.alpha_rate().params().tolist()
        self._alpha_count_based = config.alpha_rate().count_based
        self._alpha_const = config.alpha if config.alpha_schedule == "constant" else None
        self._scratch = [0.0] * A
        self.use_mask = bool(config.use_action_mask)
        self._first_reset = True
        self._start_states: list[Any] | None = None
        #: What an algorithm keeps across episodes besides the table (Dyna's learned model, ...).
        self.memory: dict[str, Any] = {}
        self.last_obs: Any = None
        self.policy = self._prepare_policy(policy)
        self._policy_arg = policy
        self._behaviour_arg = behaviour
        self._target_probs: list[list[float]] | None = None
        self._behaviour_probs: list[list[float]] | None = None

    # ------------------------------------------------------------------ randomness
    def uniform(self) -> float:
        """The next uniform number in [0, 1) from this run's generator."""
        if self._pos == _BLOCK:
            self._buf = self.rng.random(_BLOCK)
            self._pos = 0
        u = self._buf[self._pos]
        self._pos += 1
        return float(u)

    # ------------------------------------------------------------------ table
    def row(self, obs: Any) -> int:
        """Row of the table for an observation (a new row of ``q_init`` values if unseen)."""
        k = self.key(obs)
        if self.n_known is not None:
            if not (0 <= k < self.n_known):
                raise SpaceError(f"observation {obs!r} lies outside the observation space (0..{self.n_known - 1})")
            return k
        r = self.index.get(k)
        if r is None:
            r = len(self.states)
            self.index[k] = r
            self.states.append(k)
            init = float(self.config.q_init)
            self.Q.append([init] * self.n_actions)
            if self.Q2 is not None:
                self.Q2.append([init] * self.n_actions)
            self.N.append([0] * self.n_actions)
            self.V.append(init)
            self.NV.append(0)
            self.C.append(0.0)
            self.CQ.append([0.0] * self.n_actions)
        return r

    # ------------------------------------------------------------------ environment
    def _mask(self, info: dict) -> list[bool] | None:
        if not self.use_mask:
            return None
        m = info.get("action_mask")
        if m is None:
            return None
        m = [bool(x) for x in np.asarray(m).ravel().tolist()]
        if len(m) != self.n_actions:
            raise SpaceError(f"info['action_mask'] has {len(m)} entries, the action space {self.n_actions}")
        return m

    def reset(self, options: dict | None = None) -> tuple[int, list[bool] | None]:
        """Start an episode; returns the start state's row and its action mask (or None).

        ``options`` go to ``env.reset`` (``{"state": obs}`` asks a resettable environment to start there).
        """
        if self._first_reset:
            obs, info = self.env.reset(seed=self.seed, options=options)
            self._first_reset = False
        else:
            obs, info = self.env.reset(options=options)
        self.steps_this_episode = 0
        self.return_this_episode = 0.0
        self.last_obs = obs
        return self.row(obs), self._mask(info)

    def step(self, a: int) -> tuple[int, float, bool, bool, list[bool] | None]:
        """Take action ``a``: ``(row', r, terminated, truncated, mask')``.

        ``truncated`` is the environment's own time limit or the config's ``max_steps``; it is
        never set together with ``terminated``.
        """
        obs, r, terminated, truncated, info = self.env.step(a)
        self.steps_this_episode += 1
        self.return_this_episode += float(r)
        self.global_step += 1
        if self.max_steps is not None and self.steps_this_episode >= self.max_steps and not terminated:
            truncated = True
        self.last_obs = obs
        return self.row(obs), float(r), bool(terminated), bool(truncated) and not terminated, self._mask(info)

    def outcome(self) -> tuple[float, int]:
        """``(undiscounted return, steps)`` of the episode so far (what an episode function returns)."""
        return self.return_this_episode, self.steps_this_episode

    def start_states(self) -> list[Any]:
        """The observations an episode may start in (``env.start_states()``), for exploring starts.

        Raises ConfigError when the environment cannot be reset to a chosen state: it must offer
        ``start_states()`` and honour ``reset(options={"state": obs})``, as every bellmanrl tabular
        environment and :class:`~bellmanrl.envs.blackjack.BlackjackExploringStarts` do.
        """
        if self._start_states is None:
            fn = getattr(self.env, "start_states", None) or getattr(self.env.unwrapped, "start_states", None)
            if fn is None:
                from bellmanrl.errors import ConfigError

                raise ConfigError(
                    f"{type(self.env.unwrapped).__name__} cannot be reset to a chosen state (no start_states() and "
                    "reset(options={'state': ...})); exploring starts need one. Every bellmanrl tabular environment "
                    "can be; for Gymnasium's Blackjack-v1 use bellmanrl/Blackjack-v0 (its exact model) or wrap it in "
                    "bellmanrl.envs.blackjack.BlackjackExploringStarts"
                )
            self._start_states = list(fn())
            if not self._start_states:
                from bellmanrl.errors import ConfigError

                raise ConfigError("the environment lists no start states")
        return self._start_states

    # ------------------------------------------------------------------ exploration and rates
    def exploration_parameter(self) -> float:
        """Current epsilon / temperature / c."""
        if self._expl_const is not None:
            return self._expl_const
        t = self.global_step if self._expl_per_step else self.episode
        return schedule_value(self._expl_params, float(t), 1.0)

    def act(self, s: int, mask: list[bool] | None = None) -> int:
        """Choose an action in row ``s`` by the configured exploration strategy."""
        q = self.Q[s] if self.Q2 is None else [x + y for x, y in zip(self.Q[s], self.Q2[s])]
        par = self.exploration_parameter()
        kind = self._expl_kind
        if mask is not None:
            return self._act_masked(q, s, mask, par)
        if kind == ex.KIND_EPSILON_GREEDY:
            return ex.epsilon_greedy_action(q, par, self.uniform(), self.uniform())
        if kind == ex.KIND_BOLTZMANN:
            return ex.boltzmann_action(q, par, self.uniform(), self._scratch)
        return ex.ucb_action(q, self.N[s], par)

    def _act_masked(self, q: list[float], s: int, mask: list[bool], par: float) -> int:
        allowed = [a for a in range(self.n_actions) if mask[a]]
        if not allowed:
            raise SpaceError(f"info['action_mask'] allows no action in state {self.states[s]!r}")
        qm = [q[a] if mask[a] else -math.inf for a in range(self.n_actions)]
        kind = self._expl_kind
        if kind == ex.KIND_EPSILON_GREEDY:
            u1, u2 = self.uniform(), self.uniform()
            if u1 < par:
                return allowed[min(int(u2 * len(allowed)), len(allowed) - 1)]
            return ex.greedy_action(qm, u2)
        if kind == ex.KIND_BOLTZMANN:
            return ex.boltzmann_action(qm, par, self.uniform(), self._scratch)
        counts = [self.N[s][a] if mask[a] else 1 for a in range(self.n_actions)]
        return ex.ucb_action(qm, counts, par)

    def next_action(self, s2: int, mask2: list[bool] | None, terminated: bool) -> tuple[int, float]:
        """SARSA's ``(a', Q(s', a'))``: the behaviour policy's next action and its value, or
        ``(0, 0.0)`` after a terminal step (no next action, nothing to bootstrap from)."""
        if terminated:
            return 0, 0.0
        a2 = self.act(s2, mask2)
        return a2, self.Q[s2][a2]

    def target_row(self, s: int, mask: list[bool] | None, table: list[list[float]] | None = None) -> list[float]:
        """The action values of row ``s`` that a target may use (masked actions set to -inf)."""
        q = (table or self.Q)[s]
        if mask is None or all(mask):
            return q
        if not any(mask):
            return [0.0] * self.n_actions
        return [q[a] if mask[a] else -math.inf for a in range(self.n_actions)]

    def behaviour_probs(self, s: int, mask: list[bool] | None) -> list[float]:
        """Action probabilities of the behaviour policy in row ``s`` (for Expected SARSA)."""
        q = self.target_row(s, mask)
        out = [0.0] * self.n_actions
        par = self.exploration_parameter()
        if self._expl_kind == ex.KIND_EPSILON_GREEDY:
            if mask is None or all(mask):
                ex.epsilon_greedy_probs(q, par, out)
            else:
                allowed = [a for a in range(self.n_actions) if mask[a]]
                sub = [q[a] for a in allowed]
                tmp = [0.0] * len(allowed)
                ex.epsilon_greedy_probs(sub, par, tmp)
                for i, a in enumerate(allowed):
                    out[a] = tmp[i]
        elif self._expl_kind == ex.KIND_BOLTZMANN:
            ex.boltzmann_probs(q, par, out)
        else:
            ex.greedy_probs(q, out)
        return out

    def rate(self, s: int, a: int) -> float:
        """The learning rate for this update of ``(s, a)`` (counts the visit)."""
        n = self.N[s]
        n[a] += 1
        if self._alpha_const is not None:
            return self._alpha_const
        return schedule_value(self._alpha_params, float(self.episode), float(n[a]))

    def count_action(self, s: int, a: int) -> None:
        """Count an action taken without an update (UCB counts every action taken)."""
        self.N[s][a] += 1

    def rate_v(self, s: int) -> float:
        """The learning rate of a state-value update of ``s`` (prediction; counts the visit)."""
        self.NV[s] += 1
        if self._alpha_const is not None:
            return self._alpha_const
        return schedule_value(self._alpha_params, float(self.episode), float(self.NV[s]))

    # ------------------------------------------------------------------ prediction policy
    def _prepare_policy(self, policy: Any):
        if policy is None or callable(policy):
            return policy
        pi = np.asarray(policy)
        if self.n_known is None:
            raise PolicyError("a policy array needs Discrete observations; pass a callable policy(obs, rng) instead")
        from bellmanrl.mdp.model import policy_matrix

        mat = policy_matrix(pi, self.n_known, self.n_actions)
        return np.cumsum(mat, axis=1).tolist()

    def policy_action(self, s: int) -> int:
        """The evaluated policy's action in row ``s`` (prediction algorithms)."""
        pol = self.policy
        if pol is None:
            return min(int(self.uniform() * self.n_actions), self.n_actions - 1)
        if callable(pol):
            a = int(pol(self.last_obs, self.rng))
            if not (0 <= a < self.n_actions):
                raise PolicyError(f"policy returned action {a}; actions are 0..{self.n_actions - 1}")
            return a
        cum = pol[s]
        u = self.uniform()
        for a in range(self.n_actions - 1):
            if u < cum[a]:
                return a
        return self.n_actions - 1

    def _load_initial(self, initial: Any, tables: int) -> None:
        """Start from a given table: ``(S, A)`` action values or ``(S,)`` state values (Discrete states)."""
        arr = np.asarray(initial, dtype=np.float64)
        if self.n_known is None:
            raise SpaceError("a starting table needs Discrete observations (its rows are the state indices)")
        if arr.shape == (self.n_known, self.n_actions):
            self.Q = arr.tolist()
            if self.Q2 is not None:
                self.Q2 = arr.tolist()
        elif arr.shape == (self.n_known,):
            self.V = arr.tolist()
        else:
            raise SpaceError(f"starting table has shape {arr.shape}; expected ({self.n_known}, {self.n_actions}) or "
                             f"({self.n_known},)")

    def _probability_rows(self, policy: Any, what: str) -> list[list[float]]:
        if callable(policy):
            raise PolicyError(f"off-policy Monte Carlo needs the {what} policy's probabilities, not a callable")
        if self.n_known is None:
            raise PolicyError("off-policy Monte Carlo needs Discrete observations to index its policies")
        from bellmanrl.mdp.model import policy_matrix

        if policy is None:
            return [[1.0 / self.n_actions] * self.n_actions for _ in range(self.n_known)]
        return policy_matrix(policy, self.n_known, self.n_actions).tolist()

    def target_probs(self) -> list[list[float]]:
        """pi(a|s) of the evaluated policy as rows (uniform when none was given)."""
        if self._target_probs is None:
            self._target_probs = self._probability_rows(self._policy_arg, "target")
        return self._target_probs

    def behaviour_matrix(self) -> list[list[float]]:
        """b(a|s) of the behaviour policy of off-policy prediction (uniform when none was given)."""
        if self._behaviour_probs is None:
            self._behaviour_probs = self._probability_rows(self._behaviour_arg, "behaviour")
        return self._behaviour_probs

    def draw(self, probs: list[float]) -> int:
        """An action drawn from a row of probabilities."""
        u = self.uniform()
        acc = 0.0
        for a in range(self.n_actions - 1):
            acc += probs[a]
            if u < acc:
                return a
        return self.n_actions - 1

    # ------------------------------------------------------------------ results
    def q_array(self, which: int = 0) -> np.ndarray:
        """The table as an ``(n_rows, A)`` array (Double Q: the average of both tables)."""
        if self.Q2 is not None and which == 0:
            return (np.asarray(self.Q, dtype=np.float64) + np.asarray(self.Q2, dtype=np.float64)) / 2.0
        return np.asarray(self.Q, dtype=np.float64).reshape(-1, self.n_actions)

    def v_array(self) -> np.ndarray:
        """State values of a prediction run."""
        return np.asarray(self.V, dtype=np.float64)


def play_episode(run: GenericRun, choose: Callable[[int, Any], int], first_action: int | None = None,
                 options: dict | None = None) -> tuple[list[int], list[int], list[float], bool, int]:
    """Play one whole episode, choosing ``choose(row, mask) -> action`` (``first_action`` first, if given).

    Returns ``(states, actions, rewards, terminated, last)``: the rows visited and the actions taken
    at each step, the rewards received, whether the episode ended in a terminal state (else a time
    limit cut it), and the row it stopped in. The Monte Carlo methods learn from this record.
    """
    s, mask = run.reset(options)
    a = first_action if first_action is not None else choose(s, mask)
    states, actions, rewards = [], [], []
    while True:
        s2, r, terminated, truncated, mask2 = run.step(a)
        states.append(s)
        actions.append(a)
        rewards.append(r)
        if terminated or truncated:
            return states, actions, rewards, terminated, s2
        s, mask = s2, mask2
        a = choose(s, mask)


def run_generic(
    episode_fn: Callable[[GenericRun], tuple[float, int]],
    make_env: Callable[[], Any],
    config: TabularConfig,
    seed: int,
    gamma: float,
    tables: int = 1,
    policy: Any = None,
    snapshot_every: int = 0,
    prediction: bool = False,
    close: bool = True,
    behaviour: Any = None,
    initial: Any = None,
) -> dict[str, Any]:
    """Run one seed on the generic path; returns the table, returns per episode and snapshots."""
    env = make_env()
    run = GenericRun(env, config, seed, gamma, tables=tables, policy=policy, behaviour=behaviour, initial=initial)
    E = config.episodes
    returns = np.zeros(E)
    lengths = np.zeros(E, dtype=np.int64)
    snaps = []
    try:
        for ep in range(E):
            run.episode = ep
            g, n = episode_fn(run)
            returns[ep] = g
            lengths[ep] = n
            if snapshot_every and (ep + 1) % snapshot_every == 0:
                snaps.append(run.v_array().copy() if prediction else run.q_array())
    finally:
        if close and hasattr(env, "close"):
            env.close()
    return {
        "run": run,
        "returns": returns,
        "lengths": lengths,
        "snapshots": snaps,
    }


def run_generic_seeds(spec, factory, config, seed_list, gamma, track_every, policy, close=True, behaviour=None,
                      initial=None):
    """Run ``seed_list`` one after another; tables aligned on the states any seed saw, first seen first."""
    t0 = time.perf_counter()
    runs = [
        run_generic(spec.episode, factory, config, seed, gamma, tables=spec.tables, policy=policy,
                    snapshot_every=track_every, prediction=spec.kind == "prediction", close=close,
                    behaviour=behaviour, initial=initial)
        for seed in seed_list
    ]
    wall = time.perf_counter() - t0
    first = runs[0]["run"]
    if first.n_known is not None:
        states: list[Any] = list(range(first.n_known))
        pos = None
    else:
        states, seen = [], {}
        for r in runs:
            for k in r["run"].states:
                if k not in seen:
                    seen[k] = len(states)
                    states.append(k)
        pos = seen
    n, A = len(states), first.n_actions

    def aligned(run, table: np.ndarray, fill: float) -> np.ndarray:
        if pos is None:
            return table
        out = np.full((n,) + table.shape[1:], fill)
        for i, k in enumerate(run.states):
            out[pos[k]] = table[i]
        return out

    init = float(config.q_init)
    if spec.kind == "control":
        Q = np.stack([aligned(r["run"], r["run"].q_array().reshape(-1, A), init) for r in runs])
        V = None
    else:
        Q = None
        V = np.stack([aligned(r["run"], r["run"].v_array(), init) for r in runs])
    snaps = None
    if track_every:
        snaps = np.stack([np.stack(r["snapshots"]) if r["snapshots"] else np.zeros((0,) + (Q.shape[1:] if Q is not None else V.shape[1:])) for r in runs])
    return {
        "Q_seeds": Q,
        "V_seeds": V,
        "returns": np.stack([r["returns"] for r in runs]),
        "lengths": np.stack([r["lengths"] for r in runs]),
        "snaps": snaps,
        "wall": wall,
        "compile_s": 0.0,
        "states": states,
    }
