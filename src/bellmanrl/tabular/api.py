"""``learn``: one entry point for every tabular algorithm, on either execution path.

>>> from bellmanrl.tabular import learn, TabularConfig
>>> res = learn("q-learning", "bellmanrl/FrozenLake-v0", TabularConfig(episodes=5000), seeds=4)
>>> res.policy, res.final_returns, res.path          # doctest: +SKIP

``env`` may be any id the one door resolves (:func:`bellmanrl.envs.make`), a ``gymnasium.Env``,
a zero-argument callable returning one, or a :class:`~bellmanrl.mdp.TabularMDP`. With
``path="auto"`` a run takes the compiled fast path when the environment draws its steps from
an exact model (:func:`bellmanrl.envs.model_of`: ``env.unwrapped.mdp``, or a Gymnasium
toy-text ``P`` table) and nothing needs the environment object itself (action masks, a
callable policy); otherwise the generic Python loop. Whenever a model exists (a simulator's
too), the result is measured against its exact answer.
"""

from __future__ import annotations

import difflib
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from bellmanrl.errors import ConfigError, UnknownAlgorithmError, UnknownEnvironmentError
from bellmanrl.mdp.model import TabularMDP, policy_matrix
from bellmanrl.stats import final_return
from bellmanrl.tabular import (
    double_q,
    dyna,
    expected_sarsa,
    kernels,
    mc_control,
    mc_exploring_starts,
    mc_prediction,
    n_step,
    off_policy_mc,
    prioritized_sweeping,
    q_learning,
    sarsa,
    sarsa_lambda,
    td0,
    td_prediction,
)
from bellmanrl.tabular.config import DEFAULT_MAX_STEPS, TabularConfig
from bellmanrl.tabular.exact import evaluate_policy_exact, greedy_policy, optimal_values, start_value
from bellmanrl.tabular.generic import check_action_space, observation_key_fn, run_generic


@dataclass(frozen=True)
class AlgorithmSpec:
    """What ``learn`` needs to know about an algorithm."""

    name: str
    kind: str  # "control" or "prediction"
    episode: Callable  # generic-path episode function
    code: int  # kernel code
    tables: int = 1
    summary: str = ""
    #: What the algorithm needs of an environment: "episodic" (it learns when an episode ends, so
    #: episodes must end: a terminal state or a time limit), "start-state" (resettable to a chosen
    #: state: exploring starts), "deterministic" (its learned model keeps one outcome per pair).
    #: TD methods, which learn every step, need none of these. An exact model is never needed:
    #: it selects the compiled path and gives the exact answer to compare with.
    needs: tuple[str, ...] = ()
    #: Whether a compiled kernel exists (else every run takes the generic path).
    fast: bool = True


ALGORITHMS: dict[str, AlgorithmSpec] = {
    spec.name: spec
    for spec in (
        AlgorithmSpec("mc-first-visit", "prediction", mc_prediction.first_visit_episode, kernels.CODE_MC_FIRST_VISIT,
                      summary="first-visit Monte Carlo prediction of v_pi", needs=("episodic",)),
        AlgorithmSpec("mc-every-visit", "prediction", mc_prediction.every_visit_episode, kernels.CODE_MC_EVERY_VISIT,
                      summary="every-visit Monte Carlo prediction of v_pi", needs=("episodic",)),
        AlgorithmSpec("td0", "prediction", td0.episode, kernels.CODE_TD0, summary="TD(0) prediction of v_pi"),
        AlgorithmSpec("mc-control", "control", mc_control.episode, kernels.CODE_MC_CONTROL,
                      summary="on-policy first-visit Monte Carlo control, epsilon-soft", needs=("episodic",)),
        AlgorithmSpec("sarsa", "control", sarsa.episode, kernels.CODE_SARSA, summary="on-policy TD control"),
        AlgorithmSpec("q-learning", "control", q_learning.episode, kernels.CODE_Q_LEARNING,
                      summary="off-policy TD control"),
        AlgorithmSpec("expected-sarsa", "control", expected_sarsa.episode, kernels.CODE_EXPECTED_SARSA,
                      summary="TD control with the expected next value"),
        AlgorithmSpec("double-q", "control", double_q.episode, kernels.CODE_DOUBLE_Q, tables=2,
                      summary="Double Q-learning (two tables, no maximization bias)"),
        AlgorithmSpec("n-step-sarsa", "control", n_step.episode, kernels.CODE_N_STEP_SARSA,
                      summary="n-step SARSA (config.n_step; n = 1 is SARSA)"),
        AlgorithmSpec("sarsa-lambda", "control", sarsa_lambda.episode, kernels.CODE_SARSA_LAMBDA,
                      summary="SARSA(lambda) with eligibility traces (config.lambda_, config.trace)"),
        AlgorithmSpec("mc-exploring-starts", "control", mc_exploring_starts.episode, kernels.CODE_MC_EXPLORING_STARTS,
                      summary="Monte Carlo control with exploring starts, greedy policy (Fig. 5.2)",
                      needs=("episodic", "start-state")),
        AlgorithmSpec("off-policy-mc-prediction", "prediction", off_policy_mc.prediction_episode,
                      kernels.CODE_OFF_POLICY_MC_PREDICTION,
                      summary="off-policy MC prediction of v_pi from a behaviour policy (config.importance_sampling)",
                      needs=("episodic",)),
        AlgorithmSpec("n-step-td", "prediction", td_prediction.n_step_episode, kernels.CODE_N_STEP_TD,
                      summary="n-step TD prediction (config.n_step; n = 1 is TD(0))"),
        AlgorithmSpec("td-lambda", "prediction", td_prediction.lambda_return_episode, kernels.CODE_TD_LAMBDA,
                      summary="offline lambda-return algorithm (config.lambda_)", needs=("episodic",)),
        AlgorithmSpec("td-lambda-online", "prediction", td_prediction.td_lambda_online_episode,
                      kernels.CODE_TD_LAMBDA_ONLINE,
                      summary="TD(lambda) with eligibility traces (config.lambda_, config.trace)"),
        AlgorithmSpec("off-policy-mc", "control", off_policy_mc.control_episode, kernels.CODE_OFF_POLICY_MC,
                      summary="off-policy MC control: epsilon-greedy behaviour, greedy target, importance sampling",
                      needs=("episodic",)),
        AlgorithmSpec("dyna-q", "control", dyna.episode, kernels.CODE_DYNA_Q, needs=("deterministic",),
                      summary="Q-learning plus planning_steps updates from a learned model per step"),
        AlgorithmSpec("dyna-q-plus", "control", dyna.plus_episode, kernels.CODE_DYNA_Q_PLUS, needs=("deterministic",),
                      summary="Dyna-Q with the exploration bonus kappa sqrt(tau) (changing environments)"),
        AlgorithmSpec("prioritized-sweeping", "control", prioritized_sweeping.episode, kernels.CODE_PRIORITIZED_SWEEPING,
                      needs=("deterministic",),
                      summary="planning by a priority queue of large updates (config.planning_steps, theta)"),
    )
}
PATHS = ("auto", "fast", "generic")


@dataclass
class LearnResult:
    """Everything a tabular learning run produced.

    Tables are indexed by ``states`` (the environment's state indices ``0..S-1`` for
    ``Discrete`` observations; the observed keys in first-seen order otherwise).
    """

    algo: str
    config: TabularConfig
    path: str
    seeds: list[int]
    states: list[Any]
    #: Mean over seeds of the action values, ``(n_states, A)`` (None for prediction).
    Q: np.ndarray | None
    #: Per-seed action values, ``(seeds, n_states, A)`` (None for prediction).
    Q_per_seed: np.ndarray | None
    #: State values: ``max_a Q`` of the mean table (control) or the mean estimate (prediction).
    V: np.ndarray
    V_per_seed: np.ndarray
    #: Greedy policy of the mean Q (lowest index on ties); None for prediction.
    policy: np.ndarray | None
    #: Undiscounted return of every episode, ``(seeds, episodes)``.
    returns: np.ndarray
    #: Steps of every episode, ``(seeds, episodes)``.
    lengths: np.ndarray
    #: Per seed: mean return over the last 10% of episodes (at least one).
    final_returns: np.ndarray
    env_steps: int
    wall_seconds: float
    compile_seconds: float
    gamma: float
    #: Episodes after which the tracked curves were measured (empty without tracking).
    track_episodes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: ``||V_learned - V_target||_inf`` over non-terminal states, ``(seeds, n_track)``; the target
    #: is V* for control and v_pi for prediction.
    value_error: np.ndarray | None = None
    #: Root-mean-square version of ``value_error`` over non-terminal states.
    value_rmse: np.ndarray | None = None
    #: Exact start-state value of the greedy policy at each tracked episode, ``(seeds, n_track)``.
    greedy_value: np.ndarray | None = None
    #: V* (control) or v_pi (prediction) when a model exists, else None.
    V_target: np.ndarray | None = None
    #: Exact start value of the final greedy policy and of the optimum (control with a model).
    final_greedy_value: float | None = None
    optimal_start_value: float | None = None
    mdp: TabularMDP | None = field(default=None, repr=False)

    @property
    def steps_per_second(self) -> float:
        """Environment steps per wall-clock second (compilation excluded)."""
        return self.env_steps / self.wall_seconds if self.wall_seconds > 0 else float("inf")

    @property
    def V_star(self) -> np.ndarray | None:
        """Alias of ``V_target`` for control runs."""
        return self.V_target

    def q_table(self) -> dict[Any, np.ndarray]:
        """The mean table as ``{state: Q row}``."""
        if self.Q is None:
            raise ConfigError(f"{self.algo} is a prediction algorithm: it learns V, not Q")
        return {s: self.Q[i] for i, s in enumerate(self.states)}

    def summary(self) -> str:
        """A few lines for people."""
        lines = [
            f"{self.algo} on the {self.path} path: {len(self.seeds)} seed(s) x {self.config.episodes} episodes, "
            f"{self.env_steps:,} env steps in {self.wall_seconds:.3f} s ({self.steps_per_second:,.0f} steps/s; "
            f"compile {self.compile_seconds:.2f} s)",
            f"final return (mean of last 10% of episodes) per seed: "
            + ", ".join(f"{x:.3f}" for x in self.final_returns),
        ]
        if self.final_greedy_value is not None and self.optimal_start_value is not None:
            lines.append(
                f"greedy policy's exact start value {self.final_greedy_value:.4f} vs optimum {self.optimal_start_value:.4f}"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (what ``bellmanrl learn --json`` prints)."""
        mean_curve = self.returns.mean(axis=0)
        step = max(1, mean_curve.size // 200)
        out: dict[str, Any] = {
            "algo": self.algo,
            "path": self.path,
            "episodes": self.config.episodes,
            "seeds": self.seeds,
            "gamma": self.gamma,
            "states": [s if isinstance(s, (int, str)) else list(s) if isinstance(s, tuple) else str(s) for s in self.states],
            "Q": None if self.Q is None else self.Q,
            "V": self.V,
            "policy": None if self.policy is None else self.policy,
            "env_steps": self.env_steps,
            "wall_seconds": self.wall_seconds,
            "compile_seconds": self.compile_seconds,
            "steps_per_second": self.steps_per_second,
            "final_returns": self.final_returns,
            "learning_curve": {"episode": np.arange(0, mean_curve.size, step) + 1, "mean_return": mean_curve[::step]},
            "config": self.config.to_dict(),
        }
        if self.value_error is not None:
            out["tracking"] = {
                "episode": self.track_episodes,
                "value_error": self.value_error.mean(axis=0),
                "greedy_value": None if self.greedy_value is None else self.greedy_value.mean(axis=0),
            }
        if self.final_greedy_value is not None:
            out["greedy_start_value"] = self.final_greedy_value
            out["optimal_start_value"] = self.optimal_start_value
        return out


# ---------------------------------------------------------------------- resolution helpers
def get_algorithm(name: str) -> AlgorithmSpec:
    """The spec of an algorithm by name (case-insensitive, ``_`` or ``-``), else UnknownAlgorithmError."""
    key = str(name).strip().lower().replace("_", "-")
    aliases = {"qlearning": "q-learning", "q": "q-learning", "td": "td0", "td-0": "td0", "doubleq": "double-q",
               "double-q-learning": "double-q", "mc": "mc-control", "expectedsarsa": "expected-sarsa",
               "nstep-sarsa": "n-step-sarsa", "n-step": "n-step-sarsa", "sarsa(lambda)": "sarsa-lambda",
               "sarsa-λ": "sarsa-lambda", "mc-es": "mc-exploring-starts",
               "nstep-td": "n-step-td", "dynaq": "dyna-q", "dyna-q+": "dyna-q-plus", "td(lambda)": "td-lambda", "td-λ": "td-lambda"}
    key = aliases.get(key, key)
    if key in ALGORITHMS:
        return ALGORITHMS[key]
    close = difflib.get_close_matches(key, list(ALGORITHMS), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise UnknownAlgorithmError(f"unknown tabular algorithm {name!r}{hint} (known: {', '.join(ALGORITHMS)})")


#: Wrappers that leave an environment's dynamics as its model says (time limits, checks, statistics).
BENIGN_WRAPPERS = {"TimeLimit", "OrderEnforcing", "PassiveEnvChecker", "RecordEpisodeStatistics", "EnvCompatibility"}


def _dynamics_wrappers(env) -> list[str]:
    """Names of the wrappers around ``env`` that could change what its model predicts."""
    import gymnasium

    out = []
    while isinstance(env, gymnasium.Wrapper):
        name = type(env).__name__
        if name not in BENIGN_WRAPPERS:
            out.append(name)
        env = env.env
    return out


def _model_env(mdp: TabularMDP):
    from bellmanrl.envs.tabular_env import TabularEnv

    return TabularEnv(mdp)


def _seed_list(seeds: int | list[int], base: int) -> list[int]:
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ConfigError(f"seeds must be at least 1, got {seeds}")
        return [base + k for k in range(int(seeds))]
    out = [int(s) for s in seeds]
    if not out:
        raise ConfigError("seeds must name at least one seed")
    return out


# ---------------------------------------------------------------------- learn
def learn(
    algo: str,
    env: Any,
    config: TabularConfig | dict | None = None,
    *,
    seeds: int | list[int] = 1,
    path: str = "auto",
    track_every: int = 0,
    policy: Any = None,
    env_kwargs: dict | None = None,
    gym_packages: list[str] | tuple[str, ...] | None = None,
    threads: int | None = None,
    exact: bool = True,
    behaviour: Any = None,
    initial: Any = None,
) -> LearnResult:
    """Run a tabular algorithm for ``config.episodes`` episodes on each of several seeds.

    Parameters
    ----------
    algo : str
        One of :data:`ALGORITHMS` (``"q-learning"``, ``"sarsa"``, ``"td0"``, ...).
    env : str, gymnasium.Env, callable or TabularMDP
        The problem. A callable is called once per seed on the generic path.
    config : TabularConfig or dict, optional
        Hyperparameters (a dict is passed to :meth:`TabularConfig.from_dict`).
    seeds : int or list of int
        Number of seeds (``config.seed + k``) or the seeds themselves.
    path : {"auto", "fast", "generic"}
        Execution path; "fast" needs an exact model.
    track_every : int
        When > 0 and a model exists: every ``track_every`` episodes, measure
        ``||V_learned - V*||`` (``v_pi`` for prediction) and the exact value of the greedy policy.
    policy : array or callable, optional
        The evaluated policy of a prediction algorithm: ``(S,)`` actions or ``(S, A)``
        probabilities; on the generic path also ``policy(obs, rng) -> action``. Default uniform.
    env_kwargs : dict, optional
        Keyword arguments when ``env`` is an id.
    gym_packages : list of str, optional
        Modules imported before ``env`` is looked up (they register it).
    threads : int, optional
        Fast path: number of threads running seeds at once (default: every core this process may use).
    exact : bool
        When a model exists, compare with the exact answer at the end (``V_target``,
        ``final_greedy_value``, ``optimal_start_value``; V* is cached per model). False skips it,
        for tuning loops on large models; tracking (``track_every``) still needs it.
    behaviour : array, optional
        Off-policy prediction: the behaviour policy's ``(S,)`` actions or ``(S, A)`` probabilities
        (default uniform); it must give every action of the target policy a positive probability.
    initial : array, optional
        Start from this table instead of ``config.q_init``: ``(S, A)`` action values (control) or
        ``(S,)`` state values (prediction), indexed by the environment's state indices.

    Returns
    -------
    LearnResult

    Raises
    ------
    UnknownAlgorithmError, UnknownEnvironmentError, ConfigError, SpaceError, PolicyError
    """
    spec = get_algorithm(algo)
    if config is None:
        config = TabularConfig()
    elif isinstance(config, dict):
        config = TabularConfig.from_dict(config)
    elif not isinstance(config, TabularConfig):
        raise ConfigError(f"config must be a TabularConfig or a dict, got {type(config).__name__}")
    if path not in PATHS:
        raise ConfigError(f"path must be one of {', '.join(PATHS)}, got {path!r}")
    if int(track_every) < 0:
        raise ConfigError(f"track_every must be non-negative, got {track_every}")
    from bellmanrl.resources import check_memory

    # returns and lengths of every episode of every seed are kept (16 bytes each, with the copies made)
    n_seeds = int(seeds) if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool) else 1
    check_memory(48.0 * max(n_seeds, 1) * config.episodes, f"{n_seeds} seed(s) x {config.episodes} episodes")
    seed_list = _seed_list(seeds, config.seed)
    check_memory(48.0 * len(seed_list) * config.episodes, f"{len(seed_list)} seed(s) x {config.episodes} episodes")

    # -- what is the problem?
    created = None
    reuse = False
    factory: Callable[[], Any]
    if isinstance(env, TabularMDP):
        mdp = env
        samples = True
        spec_steps = None
        factory = lambda: _model_env(mdp)  # noqa: E731
    else:
        if isinstance(env, str):
            from bellmanrl.envs import make

            created = make(env, gym_packages=gym_packages, **(env_kwargs or {}))
            instance = created
            factory = lambda: created  # noqa: E731  (one environment, reset with each seed's seed)
            reuse = True
        elif hasattr(env, "step") and hasattr(env, "reset") and not isinstance(env, type):
            instance = env
            factory = lambda: env  # noqa: E731  (reused; each seed resets it with its seed)
            reuse = True
        elif callable(env):
            instance = env()
            created = instance
            factory = env
        else:
            raise ConfigError(f"env must be an id, a gymnasium.Env, a callable or a TabularMDP, got {type(env).__name__}")
        check_action_space(instance.action_space)
        observation_key_fn(instance.observation_space)  # raises SpaceError for continuous spaces
        from bellmanrl.envs import model_of

        found = model_of(instance)
        mdp = found.mdp if found is not None else None
        # The fast path samples the model itself: only where the environment draws its steps from it.
        samples = found is not None and found.samples_model
        if mdp is not None and path == "auto" and _dynamics_wrappers(instance):
            mdp, samples = None, False  # a wrapper may change rewards or dynamics: learn on the wrapped env itself
        spec_obj = getattr(instance, "spec", None)
        spec_steps = getattr(spec_obj, "max_episode_steps", None) if spec_obj is not None else None
        # An environment that truncates itself (no TimeLimit wrapper) says so by `episode_horizon`;
        # the fast path must stop its episodes there too, or it would learn a different problem.
        spec_steps = spec_steps or getattr(getattr(instance, "unwrapped", instance), "episode_horizon", None)
    gamma = config.gamma if config.gamma is not None else (mdp.gamma if mdp is not None else 0.99)

    needs_env = config.use_action_mask or callable(policy)
    if path == "auto":
        chosen = "fast" if (samples and not needs_env and spec.fast) else "generic"
    elif path == "fast":
        if not spec.fast:
            raise ConfigError(f"{spec.name} has no compiled kernel; use path='generic' or 'auto'")
        if not samples:
            raise ConfigError("path='fast' needs an environment that carries an exact model (env.unwrapped.mdp)")
        if needs_env:
            raise ConfigError("path='fast' cannot use action masks or a callable policy; use path='generic'")
        chosen = "fast"
    else:
        chosen = "generic"

    if spec.kind == "prediction" and policy is not None and not callable(policy) and mdp is not None:
        policy_matrix(policy, mdp.n_states, mdp.n_actions)  # validate early, named PolicyError
    if spec.code == kernels.CODE_OFF_POLICY_MC and config.epsilon <= 0.0:
        raise ConfigError("off-policy-mc behaves epsilon-greedy and needs epsilon > 0 (the behaviour must cover "
                          "the greedy target)")
    if behaviour is not None and spec.code != kernels.CODE_OFF_POLICY_MC_PREDICTION:
        raise ConfigError("a behaviour policy is for off-policy-mc-prediction")
    if spec.code == kernels.CODE_OFF_POLICY_MC_PREDICTION:
        _check_coverage(policy, behaviour, mdp)
    if initial is not None:
        initial = np.asarray(initial, dtype=np.float64)
        if not np.all(np.isfinite(initial)):
            raise ConfigError("the starting table holds a NaN or infinite value")
        if mdp is not None:
            want = (mdp.n_states, mdp.n_actions) if spec.kind == "control" else (mdp.n_states,)
            if initial.shape != want:
                raise ConfigError(f"starting table has shape {initial.shape}; {spec.name} on this model needs {want}")
    try:
        if chosen == "fast":
            out = _run_fast(spec, mdp, config, seed_list, gamma, config.max_steps or spec_steps or DEFAULT_MAX_STEPS,
                            track_every, policy, threads, behaviour, initial)
        else:
            # an environment without a time limit of its own gets DEFAULT_MAX_STEPS, so no episode runs forever
            steps_cap = config.max_steps or (None if spec_steps else DEFAULT_MAX_STEPS)
            out = _run_generic(spec, factory, config.replace(max_steps=steps_cap) if steps_cap != config.max_steps
                               else config, seed_list, gamma, track_every if mdp is not None else 0, policy,
                               close=not reuse, behaviour=behaviour, initial=initial)
    finally:
        if created is not None and hasattr(created, "close"):
            created.close()
    return _finish(spec, config, chosen, seed_list, gamma, mdp, track_every, policy, exact=exact or bool(track_every),
                   **out)


def _check_coverage(policy, behaviour, mdp) -> None:
    """Off-policy prediction needs probability arrays, and b(a|s) > 0 wherever pi(a|s) > 0."""
    if callable(policy) or callable(behaviour):
        raise ConfigError("off-policy-mc-prediction needs the target and behaviour policies as arrays of probabilities")
    if mdp is None:
        return
    S, A = mdp.n_states, mdp.n_actions
    pi = np.full((S, A), 1.0 / A) if policy is None else policy_matrix(policy, S, A)
    b = np.full((S, A), 1.0 / A) if behaviour is None else policy_matrix(behaviour, S, A)
    bad = np.argwhere((pi > 0) & (b <= 0) & ~mdp.terminal[:, None])
    if bad.size:
        s, a = (int(x) for x in bad[0])
        raise ConfigError(f"the behaviour policy never takes action {mdp.action_labels[a]} in state "
                          f"{mdp.state_labels[s]}, which the target policy takes (importance sampling needs coverage)")


def _run_fast(spec, mdp, config, seed_list, gamma, max_steps, track_every, policy, threads, behaviour=None,
              initial=None):
    arr = mdp.sampling_arrays()
    S, A, K, E = mdp.n_states, mdp.n_actions, len(seed_list), config.episodes
    n_snap = E // track_every if track_every else 0
    rng = kernels.seed_states(seed_list)
    returns = np.zeros((K, E))
    lengths = np.zeros((K, E), dtype=np.int64)
    if threads is not None and int(threads) < 1:
        raise ConfigError(f"threads must be at least 1, got {threads}")
    common = dict(alpha_params=config.alpha_rate().params(), n=config.n_step, lam=config.lambda_,
                  replacing=config.trace == "replacing", planning_steps=config.planning_steps, kappa=config.kappa,
                  theta=config.theta, epsilon=config.epsilon, ordinary=config.importance_sampling == "ordinary")
    if spec.kind == "control":
        expl = config.exploration_strategy()
        common.update(kind=expl.kind, expl=expl.schedule.params())
        T = np.full((K, S, A), float(config.q_init))
        if initial is not None:
            T[:] = initial
        # Double Q's second table (the others get a table of the same shape, unused)
        T2 = T.copy() if spec.tables == 2 else np.zeros((K, S, A))
    else:
        pol = np.full((S, A), 1.0 / A) if policy is None else policy_matrix(policy, S, A)
        b = np.full((S, A), 1.0 / A) if behaviour is None else policy_matrix(behaviour, S, A)
        common.update(policy_cum=np.cumsum(pol, axis=1), target=pol, behaviour=b)
        T = np.full((K, S), float(config.q_init))
        if initial is not None:
            T[:] = initial
        T2 = T
    snaps = np.zeros((K, n_snap) + T.shape[1:])

    def call(episodes, Ta, T2a, ret, lens, sn, st):
        params = kernels.kernel_params(gamma, episodes, max_steps, track_every, **common)
        kernels.run_seeds(spec.code, arr, params, st, Ta, T2a, ret, lens, sn, threads=threads)

    t0 = time.perf_counter()  # compiles (or loads from Numba's cache) on one seed and no episode
    call(0, T[:1].copy(), T2[:1].copy(), returns[:1, :0].copy(), lengths[:1, :0].copy(), snaps[:1].copy(),
         rng[:1].copy())
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    call(E, T, T2, returns, lengths, snaps, rng)
    wall = time.perf_counter() - t0
    control = spec.kind == "control"
    if spec.tables == 2:
        T = (T + T2) / 2.0
    return {"Q_seeds": T if control else None, "V_seeds": None if control else T, "returns": returns,
            "lengths": lengths, "snaps": snaps, "wall": wall, "compile_s": compile_s, "states": list(range(S))}


def _run_generic(spec, factory, config, seed_list, gamma, track_every, policy, close=True, behaviour=None,
                 initial=None):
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


def _finish(spec, config, chosen, seed_list, gamma, mdp, track_every, policy, *, exact=True, Q_seeds, V_seeds,
            returns, lengths, snaps, wall, compile_s, states) -> LearnResult:
    E = config.episodes
    if mdp is not None and len(states) == mdp.n_states and mdp.terminal.any():
        # terminal states have value 0 by definition; their never-updated entries hold q_init
        if Q_seeds is not None:
            Q_seeds[:, mdp.terminal, :] = 0.0
        if V_seeds is not None:
            V_seeds[:, mdp.terminal] = 0.0
    final = final_return(returns, axis=1)
    if spec.kind == "control":
        Q = Q_seeds.mean(axis=0)
        V_seeds = Q_seeds.max(axis=2)
        V = Q.max(axis=1)
        pi = greedy_policy(Q)
    else:
        Q, pi = None, None
        V = V_seeds.mean(axis=0)
    res = LearnResult(
        algo=spec.name, config=config, path=chosen, seeds=seed_list, states=states, Q=Q, Q_per_seed=Q_seeds, V=V,
        V_per_seed=V_seeds, policy=pi, returns=returns, lengths=lengths, final_returns=final,
        env_steps=int(lengths.sum()), wall_seconds=float(wall), compile_seconds=float(compile_s), gamma=float(gamma),
        mdp=mdp,
    )
    if mdp is None or len(states) != mdp.n_states or not exact:
        return res
    m = mdp if gamma == mdp.gamma else mdp.with_gamma(gamma)
    keep = ~m.terminal
    if spec.kind == "control":
        target = optimal_values(mdp, gamma)  # cached per model and discount
        res.optimal_start_value = start_value(m, target)
        res.final_greedy_value = start_value(m, evaluate_policy_exact(m, pi))
    else:
        pol = np.full((m.n_states, m.n_actions), 1.0 / m.n_actions) if policy is None or callable(policy) else policy
        target = evaluate_policy_exact(m, pol)
    res.V_target = target
    if track_every and snaps is not None and snaps.shape[1] > 0:
        K, n = snaps.shape[0], snaps.shape[1]
        err = np.zeros((K, n))
        rmse = np.zeros((K, n))
        gv = np.zeros((K, n)) if spec.kind == "control" else None
        for k in range(K):
            for j in range(n):
                snap = snaps[k, j]
                v = snap.max(axis=1) if spec.kind == "control" else snap
                d = (v - target)[keep]
                err[k, j] = float(np.max(np.abs(d))) if d.size else 0.0
                rmse[k, j] = float(np.sqrt(np.mean(d**2))) if d.size else 0.0
                if gv is not None:
                    gv[k, j] = start_value(m, evaluate_policy_exact(m, greedy_policy(snap)))
        res.track_episodes = (np.arange(n) + 1) * int(track_every)
        res.value_error, res.value_rmse, res.greedy_value = err, rmse, gv
    return res


__all__ = ["ALGORITHMS", "AlgorithmSpec", "LearnResult", "PATHS", "get_algorithm", "learn"]
