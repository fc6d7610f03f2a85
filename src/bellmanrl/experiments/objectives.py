"""How an algorithm, an environment and a set of hyperparameters become one number.

A trial of ``bellmanrl tune`` and a cell of ``bellmanrl compare`` both run one algorithm with
fixed parameters on one environment for several seeds, and score each seed:

- ``measure="exact"`` (the default where the environment carries its model): the exact value
  of the learned greedy policy, ``v_pi . initial`` under the *problem's* discount
  (``mdp.gamma``, not the learner's ``gamma``, which is a hyperparameter like any other). It
  has no sampling noise, so a tuner compares parameters, not luck in evaluation.
- ``measure="return"``: the mean return of the last episodes of training (the learner's own
  ``final_returns``), for environments without a model and for deep algorithms.

The trial's value is the mean over seeds. Everything here is a plain function of picklable
data (:class:`ObjectiveSpec`, a params dict, a seed), so the same code runs in this process,
in a pool of worker processes and as a Ray task on another machine.

Algorithms are found by name (:mod:`bellmanrl.experiments.algorithms`): a tabular learner
(``bellmanrl.tabular.ALGORITHM_SPECS``), a deep one (``bellmanrl.deep.registry``), or any importable
``module:function`` with the signature ``f(params: dict, seed: int, spec: ObjectiveSpec) ->
float | (float, curve)``, so users can tune their own code with the same commands. Environments
are made and their models read once per process by :mod:`bellmanrl.experiments.environments`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bellmanrl.envs.resolve import EnvModel
from bellmanrl.errors import ConfigError, ImproperPolicyError
from bellmanrl.experiments.algorithms import algorithm_family, config_fields, known_algorithms, load_custom
from bellmanrl.experiments.environments import check_env, env_instance, env_model
from bellmanrl.stats import final_return

MEASURES = ("auto", "exact", "return")


@dataclass(frozen=True)
class ObjectiveSpec:
    """Everything but the hyperparameters and the seed: what a worker needs to run a seed."""

    algo: str | Callable[..., Any]
    """Algorithm name (tabular or deep), ``"module:function"``, or a callable objective."""
    env: str
    """Environment id (Gymnasium registry, ``bellmanrl/...`` included)."""
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Keyword arguments for the environment (``--env-kwarg``)."""
    gym_packages: tuple[str, ...] = ()
    """Modules imported before the environment is made (``--gym-packages``): they register it."""
    seeds: int = 3
    """Seeds per trial; the trial's value is their mean."""
    base_seed: int = 0
    """Seed ``i`` of a trial is ``base_seed + i``: every trial sees the same seeds."""
    episodes: int | None = None
    """Training episodes (tabular), when the parameters do not set ``episodes`` themselves."""
    fixed: Mapping[str, Any] = field(default_factory=dict)
    """Parameters fixed for every trial (``--param k=v``); the search space cannot override them."""
    measure: str = "auto"
    """``"auto"``, ``"exact"`` or ``"return"`` (see the module docstring)."""

    def __post_init__(self) -> None:
        if not isinstance(self.seeds, int) or isinstance(self.seeds, bool) or self.seeds < 1:
            raise ConfigError(f"seeds must be a positive integer, got {self.seeds!r}")
        if self.episodes is not None and (not isinstance(self.episodes, int) or self.episodes < 1):
            raise ConfigError(f"episodes must be a positive integer, got {self.episodes!r}")
        if self.measure not in MEASURES:
            raise ConfigError(f"measure must be one of {', '.join(MEASURES)}, got {self.measure!r}")

    @property
    def algo_name(self) -> str:
        """A printable name of the algorithm."""
        if callable(self.algo):
            return f"{self.algo.__module__}:{self.algo.__qualname__}"
        return str(self.algo)

    def seed_list(self) -> list[int]:
        """The seeds of one trial."""
        return [self.base_seed + i for i in range(self.seeds)]

    def settings(self) -> dict[str, Any]:
        """Plain data for the run folder's settings file."""
        return {
            "algo": self.algo_name,
            "env": self.env,
            "env_kwargs": dict(self.env_kwargs),
            "gym_packages": list(self.gym_packages),
            "seeds": self.seed_list(),
            "episodes": self.episodes,
            "fixed": dict(self.fixed),
            "measure": self.measure,
        }


@dataclass
class SeedOutcome:
    """The score of one seed, with the learning curve behind it."""

    value: float
    """The seed's score (exact greedy value or final return)."""
    measure: str
    """``"exact"``, ``"return"`` or ``"custom"``: what ``value`` is."""
    curve: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Return of every training episode, in order (may be empty for custom objectives)."""
    env_steps: int = 0
    """Environment steps taken in training."""
    seconds: float = 0.0
    """Wall time of this seed."""


# --------------------------------------------------------------------------- exact scores


def policy_value(mdp, policy: np.ndarray, horizon: int | None = None) -> float:
    """Expected return ``sum_s initial(s) v_pi(s)`` of a policy under the model's own discount.

    :func:`bellmanrl.planning.policy_value` (the ``horizon``-step value where reward is collected
    forever under ``gamma = 1``); a policy that diverges with no time limit is a
    :class:`ConfigError` of the tuning setup, since no score can be given.
    """
    from bellmanrl.planning import policy_value as exact_value

    try:
        return exact_value(mdp, policy, horizon)
    except ImproperPolicyError as exc:
        raise ConfigError(f"the greedy policy's value is undefined: {exc}") from exc


def greedy_value(mdp, Q: np.ndarray, horizon: int | None = None) -> float:
    """:func:`policy_value` of the greedy policy of ``Q`` (lowest-index tie rule)."""
    from bellmanrl.mdp import greedy

    return policy_value(mdp, greedy(np.asarray(Q)), horizon)


# --------------------------------------------------------------------------- one seed


def known_optimum(spec: ObjectiveSpec, measure: str | None) -> float | None:
    """The best score a seed can reach under ``measure``, where it is known; else None.

    ``"exact"``: ``V* . initial`` of the model under its own discount (no greedy policy beats
    it). ``"return"``: the best return the environment allows, where it fixes one
    (:data:`bellmanrl.deep.evaluation.BEST_RETURN`: CartPole's time limit). Figures draw it
    as a line, so a reader sees how far from the best a result is.
    """
    if measure == "exact":
        from bellmanrl.errors import ConvergenceError
        from bellmanrl.tabular.exact import optimal_values

        mdp = env_model(spec.env, spec.env_kwargs, spec.gym_packages).mdp
        if mdp is None:
            return None
        try:
            return float(np.dot(mdp.initial, optimal_values(mdp)))
        except ConvergenceError:  # V* diverges (reward forever under gamma = 1): no line
            return None
    if measure == "return":
        from bellmanrl.deep.evaluation import BEST_RETURN

        return BEST_RETURN.get(spec.env)
    return None


def run_seed(spec: ObjectiveSpec, params: Mapping[str, Any], seed: int) -> SeedOutcome:
    """Train ``spec.algo`` with ``params`` (plus ``spec.fixed``) for one seed and score it."""
    t0 = time.perf_counter()
    merged = {**dict(params), **dict(spec.fixed)}
    family = algorithm_family(spec.algo)
    if family == "custom":
        out = _run_custom(spec, merged, seed)
    elif family == "tabular":
        out = _run_tabular(spec, merged, seed)
    else:
        out = _run_deep(spec, merged, seed)
    if not math.isfinite(out.value):
        raise ConfigError(f"seed {seed} scored {out.value}: the objective must be finite")
    out.seconds = time.perf_counter() - t0
    return out


def run_seeds(spec: ObjectiveSpec, params: Mapping[str, Any], seeds: list[int]) -> list[SeedOutcome]:
    """:func:`run_seed` for each of ``seeds``, in order: a deep algorithm trains them together.

    Deep seeds go through :func:`bellmanrl.deep.seeds.train_many` in this process (batched where
    the algorithm has ``train_seeds``; the backend's workers are the parallelism), each scored as
    :func:`run_seed` scores it; the seconds of the batch are shared out equally. Other families
    run their seeds one after another.
    """
    seeds = [int(s) for s in seeds]
    if algorithm_family(spec.algo) != "deep" or len(seeds) == 1:
        return [run_seed(spec, params, s) for s in seeds]
    from bellmanrl.deep.run import Run
    from bellmanrl.deep.seeds import seed_configs, train_many

    t0 = time.perf_counter()
    module, config = _deep_config(spec, {**dict(params), **dict(spec.fixed)}, seeds[0])
    configs = seed_configs(config, seeds)
    results = train_many(module, configs, [Run(None) for _ in configs], workers=1)
    seconds = (time.perf_counter() - t0) / len(seeds)
    out = []
    for seed, result in zip(seeds, results):
        o = _deep_outcome(result)
        if not math.isfinite(o.value):
            raise ConfigError(f"seed {seed} scored {o.value}: the objective must be finite")
        o.seconds = seconds
        out.append(o)
    return out


def _run_custom(spec: ObjectiveSpec, params: dict, seed: int) -> SeedOutcome:
    func = load_custom(spec.algo)
    got = func(params, seed, spec)
    if isinstance(got, SeedOutcome):
        return got
    if isinstance(got, tuple):
        value, curve = got
        return SeedOutcome(float(value), "custom", np.asarray(curve, dtype=float))
    return SeedOutcome(float(got), "custom")


def _run_tabular(spec: ObjectiveSpec, params: dict, seed: int) -> SeedOutcome:
    from bellmanrl.tabular import TabularConfig, learn

    kwargs = dict(params)
    if spec.episodes is not None and "episodes" not in kwargs:
        kwargs["episodes"] = spec.episodes
    kwargs["seed"] = seed
    model = env_model(spec.env, spec.env_kwargs, spec.gym_packages)
    if model.mdp is not None and model.samples_model and not kwargs.get("use_action_mask"):
        # The environment samples from its model: hand the learner the model this process
        # already built (building Maintenance-v0's model again costs more than learning), with
        # the environment's time limit, which is what learning on the environment would use.
        if kwargs.get("max_steps") is None and model.horizon is not None:
            kwargs["max_steps"] = model.horizon
        problem: Any = model.mdp
    else:
        # One environment per process, reused by every seed (learn resets it with each seed):
        # building Maintenance-v0 builds its exact model, which costs more than many episodes.
        problem = env_instance(spec.env, spec.env_kwargs, spec.gym_packages)
    config = TabularConfig.from_dict(kwargs)  # ConfigError names an unknown or bad field
    # One thread per seed: parallelism comes from the backend's workers, and two workers each
    # spreading a seed over both cores would only fight for them.
    # exact=False: the score below is computed here; learn's own end-of-run comparison with
    # V* would solve the model again on every trial.
    result = learn(str(spec.algo), problem, config, seeds=1, threads=1, exact=False)
    if result.Q is None:
        raise ConfigError(f"{spec.algo_name} is a prediction algorithm (it learns V for a fixed policy): tune or compare control algorithms")
    returns = np.asarray(result.returns, dtype=float)
    curve = returns[0] if returns.ndim == 2 else returns.ravel()
    measure = _measure(spec, model)
    if measure == "exact":
        Q = np.asarray(result.Q_per_seed[0] if result.Q_per_seed is not None else result.Q)
        if Q.shape != (model.mdp.n_states, model.mdp.n_actions):
            raise ConfigError(f"learned table has shape {Q.shape}, the model {model.mdp.n_states}x{model.mdp.n_actions}: use --measure return")
        value = greedy_value(model.mdp, Q, model.horizon)
    else:
        value = _final_return(result, curve)
    return SeedOutcome(float(value), measure, curve, int(result.env_steps))


def _deep_config(spec: ObjectiveSpec, params: dict, seed: int):
    """``(module, config)`` of a deep algorithm for one seed of the objective."""
    from bellmanrl.deep.registry import get_algorithm, resolve_config

    if spec.episodes is not None:
        raise ConfigError("deep algorithms count their budget in environment steps: use --param total_timesteps=N, not --episodes")
    overrides = {**params, "seed": seed, "env_id": spec.env, "env_kwargs": dict(spec.env_kwargs),
                 "gym_packages": list(spec.gym_packages)}
    if "torch_threads" in {f.name for f in dataclasses.fields(get_algorithm(str(spec.algo)).Config)}:
        # One thread per run unless asked: parallelism comes from the backend's workers.
        overrides.setdefault("torch_threads", 1)
    return resolve_config(str(spec.algo), spec.env, overrides=overrides)


def _deep_outcome(result) -> SeedOutcome:
    """A deep run scored by its final return (the mean of its last 10% of episodes)."""
    curve = np.asarray(result.episode_returns, dtype=float)
    return SeedOutcome(final_return(curve), "return", curve, int(result.steps))


def _run_deep(spec: ObjectiveSpec, params: dict, seed: int) -> SeedOutcome:
    module, config = _deep_config(spec, params, seed)
    return _deep_outcome(module.train(config))


def _measure(spec: ObjectiveSpec, model: EnvModel) -> str:
    if spec.measure == "exact" and model.mdp is None:
        raise ConfigError(f"{spec.env} carries no exact model: use --measure return")
    if spec.measure == "auto":
        return "exact" if model.mdp is not None else "return"
    return spec.measure


def _final_return(result: Any, curve: np.ndarray) -> float:
    final = getattr(result, "final_returns", None)
    if final is not None and np.size(final):
        return float(np.ravel(final)[0])
    return final_return(curve)


# --------------------------------------------------------------------------- one trial


@dataclass
class TrialOutcome:
    """All seeds of one parameter set."""

    value: float
    """Mean of the seeds' values: what the tuner maximizes."""
    seeds: list[int]
    """The seeds that ran."""
    seed_values: list[float]
    """Each seed's value, in seed order."""
    measure: str
    """What the values are (``"exact"``, ``"return"``, ``"custom"``)."""
    env_steps: int = 0
    """Environment steps over all seeds."""
    seconds: float = 0.0
    """Wall time of the trial."""
    worker: str = ""
    """``host:pid`` of the process that ran it (a Ray node's, with the Ray backend)."""


class Pruned(Exception):
    """Raised by a ``report`` callback to stop a trial early (the tuner turns it into Optuna's)."""


def run_trial(
    spec: ObjectiveSpec,
    params: Mapping[str, Any],
    report: Callable[[int, float], None] | None = None,
) -> TrialOutcome:
    """Run every seed of one parameter set (a deep algorithm's seeds together, :func:`run_seeds`).

    After seed ``k`` (1-based) ``report(k, mean of the first k seeds)`` is called: these are
    the intermediate values a pruner compares between trials, so a parameter set that is
    clearly worse stops after one seed instead of ``spec.seeds``. ``report`` may raise to stop.
    """
    t0 = time.perf_counter()
    values: list[float] = []
    steps, measure = 0, "custom"
    seeds = spec.seed_list()
    if algorithm_family(spec.algo) == "deep" and len(seeds) > 1:
        # deep seeds train together (run_seeds); the first alone when a pruner may stop the trial after it
        groups = [seeds[:1], seeds[1:]] if report is not None else [seeds]
    else:
        groups = [[s] for s in seeds]
    outcomes = (out for group in groups for out in run_seeds(spec, params, group))
    for k, out in enumerate(outcomes, start=1):
        values.append(out.value)
        steps += out.env_steps
        measure = out.measure
        if report is not None and k < spec.seeds:
            report(k, float(np.mean(values)))
    worker = f"{socket.gethostname()}:{os.getpid()}"
    return TrialOutcome(float(np.mean(values)), spec.seed_list(), values, measure, steps, time.perf_counter() - t0, worker)


# Algorithms and environments by name live in their own modules; their names stay importable here.
__all__ = [
    "MEASURES",
    "ObjectiveSpec",
    "Pruned",
    "SeedOutcome",
    "TrialOutcome",
    "algorithm_family",
    "check_env",
    "config_fields",
    "env_instance",
    "env_model",
    "greedy_value",
    "known_algorithms",
    "known_optimum",
    "load_custom",
    "policy_value",
    "run_seed",
    "run_trial",
]
