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

This file resolves the problem and picks the path; the algorithms by name live in
:mod:`~bellmanrl.tabular.registry`, the compiled path in :mod:`~bellmanrl.tabular.fast_path`,
the generic one in :mod:`~bellmanrl.tabular.generic`, the result in :mod:`~bellmanrl.tabular.result`.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from bellmanrl.deprecation import renamed_attributes
from bellmanrl.errors import ConfigError
from bellmanrl.mdp.model import TabularMDP, policy_matrix
from bellmanrl.tabular import kernels
from bellmanrl.tabular.config import DEFAULT_MAX_STEPS, TabularConfig
from bellmanrl.tabular.fast_path import run_fast
from bellmanrl.tabular.generic import check_action_space, observation_key_fn, run_generic_seeds
from bellmanrl.tabular.registry import ALGORITHM_SPECS, algorithm_spec
from bellmanrl.tabular.result import LearnResult, finish
from bellmanrl.tabular.spec import AlgorithmSpec

PATHS = ("auto", "fast", "generic")


# ---------------------------------------------------------------------- resolution helpers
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
        One of :data:`ALGORITHM_SPECS` (``"q-learning"``, ``"sarsa"``, ``"td0"``, ...).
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
    spec = algorithm_spec(algo)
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
            out = run_fast(spec, mdp, config, seed_list, gamma, config.max_steps or spec_steps or DEFAULT_MAX_STEPS,
                            track_every, policy, threads, behaviour, initial)
        else:
            # an environment without a time limit of its own gets DEFAULT_MAX_STEPS, so no episode runs forever
            steps_cap = config.max_steps or (None if spec_steps else DEFAULT_MAX_STEPS)
            out = run_generic_seeds(spec, factory, config.replace(max_steps=steps_cap) if steps_cap != config.max_steps
                               else config, seed_list, gamma, track_every if mdp is not None else 0, policy,
                               close=not reuse, behaviour=behaviour, initial=initial)
    finally:
        if created is not None and hasattr(created, "close"):
            created.close()
    return finish(spec, config, chosen, seed_list, gamma, mdp, track_every, policy, exact=exact or bool(track_every),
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


#: The former names (``ALGORITHMS``, ``get_algorithm``), for one release.
__getattr__ = renamed_attributes({"ALGORITHMS": "ALGORITHM_SPECS", "get_algorithm": "algorithm_spec"}, globals(), __name__)

__all__ = ["ALGORITHM_SPECS", "AlgorithmSpec", "LearnResult", "PATHS", "algorithm_spec", "learn"]
