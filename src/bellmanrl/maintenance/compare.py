"""Compare maintenance policies on the same simulated episodes: the rows of ``bellmanrl maintenance compare``.

Every policy plays ``seeds x episodes`` episodes of the Weibull simulator with common random
numbers (:func:`bellmanrl.maintenance.simulation.simulate`), so differences between rows come
from the policies, not from luck. The learned rows are trained by
:mod:`bellmanrl.maintenance.learners`, the best thresholds found by
:mod:`bellmanrl.maintenance.thresholds`, and the result is printed and drawn by
:mod:`bellmanrl.maintenance.report`.

Scores
------
- ``return``: the discounted return ``sum_t gamma^t r_t`` of an episode -- **the objective**:
  what the exact optimum maximizes, what the learners learn (with the same ``gamma``), and
  what ``fraction`` (of the optimum's exact value) is measured on. One machine: ``exact`` is
  the policy's value ``v_pi(s_0)`` solved on the model, which the simulated mean estimates.
- ``reward``: the plain sum of the episode's rewards (the mean episode reward).
- ``availability`` (share of machine-steps working), ``breakdowns`` and planned
  ``maintenances`` per episode, and the mean realized ``1 - eta`` of planned maintenances.

Each mean carries the half-width of its Student-t 95% interval (:func:`bellmanrl.stats.t_half_width`).
Seed ``k``'s learned greedy policy plays seed ``k``'s episodes.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from bellmanrl.deprecation import renamed
from bellmanrl.errors import ConfigError
from bellmanrl.maintenance import learners
from bellmanrl.maintenance.config import MaintenanceConfig, load_config
from bellmanrl.maintenance.model import build_model
from bellmanrl.maintenance.policies import (
    Controller,
    corrective_controller,
    default_thresholds,
    exact_start_value,
    optimal_policy,
    preventive_controller,
    random_controller,
    random_policy_matrix,
    tabular_controller,
    tabulate,
)
from bellmanrl.maintenance.report import format_table, plot_rows
from bellmanrl.maintenance.simulation import SimulationStats, simulate
from bellmanrl.maintenance.thresholds import search_thresholds, search_thresholds_by_simulation
from bellmanrl.stats import t_half_width

__all__ = ["CompareSettings", "PolicyRow", "compare", "compare_policies", "format_table", "plot_rows"]


@dataclass(frozen=True)
class CompareSettings:
    """How much to run in a comparison."""

    #: Evaluation episodes per seed.
    episodes: int = 100
    #: Seeds: learners are trained once per seed; every policy plays ``seeds x episodes`` episodes.
    seeds: int = 2
    #: Training episodes of each learner and seed.
    train_episodes: int = 3000
    #: Base seed of training and evaluation.
    seed: int = 0
    #: Include the learned policies (tabular learners; independent Q-learners with several machines).
    learners: bool = True
    #: Include DQN and PPO (one machine; trained in the Weibull simulator on the vector observation).
    deep: bool = False
    #: Environment steps of each deep run (per seed).
    deep_steps: int = 20_000

    def __post_init__(self) -> None:
        for key, low in (("episodes", 1), ("seeds", 1), ("train_episodes", 1), ("seed", 0), ("deep_steps", 1)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ConfigError(f"{key} must be a whole number >= {low}, got {v!r}")


@dataclass
class PolicyRow:
    """One row of the comparison table."""

    policy: str
    mean_reward: float
    ci95: float
    mean_return: float
    return_ci95: float
    availability: float
    breakdowns: float
    maintenances: float
    mean_one_minus_eta: float | None
    invalid_actions: float
    #: Exact discounted value v_pi(s_0) on the model (one machine, tabular policies), else None.
    exact_return: float | None = None
    #: ``exact_return`` (or ``mean_return``) over the optimum's exact value (one machine).
    fraction_of_optimum: float | None = None
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _ci95(x: np.ndarray) -> float:
    """Half-width of the Student-t 95 % interval of the mean (NaN, printed as such, for one episode)."""
    return float(t_half_width(x)) if x.size > 1 else float("nan")


def _row(name: str, parts: Sequence[SimulationStats], exact: float | None = None, note: str = "") -> PolicyRow:
    cat = lambda key: np.concatenate([getattr(p, key) for p in parts])  # noqa: E731
    reward, disc = cat("reward"), cat("discounted")
    etas = [x for p in parts for x in p.one_minus_eta]
    return PolicyRow(
        policy=name,
        mean_reward=float(reward.mean()),
        ci95=_ci95(reward),
        mean_return=float(disc.mean()),
        return_ci95=_ci95(disc),
        availability=float(cat("working").mean()),
        breakdowns=float(cat("breakdowns").mean()),
        maintenances=float(cat("maintenances").mean()),
        mean_one_minus_eta=float(np.mean(etas)) if etas else None,
        invalid_actions=float(cat("invalid").mean()),
        exact_return=exact,
        note=note,
    )


def compare_policies(config: MaintenanceConfig, settings: CompareSettings | None = None,
                     echo=None) -> dict[str, Any]:
    """Compare maintenance policies on one configuration; return ``{"rows": [...], "env", "gamma", "horizon", "episodes", "seeds", ...}``.

    One-machine results also carry ``optimal_value`` (the exact ``v*(s0)``) and ``n_states``.

    One machine: corrective, preventive (thresholds half the Weibull scale), preventive-best
    (thresholds searched on the exact model), random, optimal (value iteration on the model),
    and, with ``settings.learners``, q-learning, q-learning-ucb and sarsa (and ``dqn`` and ``ppo``
    with ``settings.deep``). Several machines:
    corrective, preventive, preventive-best (thresholds searched by simulation), random,
    independent Q-learners (``iql``) and one Q-learner on the
    joint action of the centralized wrapper (``central-q-learning``).
    """
    settings = settings or CompareSettings()
    say = echo or (lambda msg: None)
    t_start = time.perf_counter()
    rows: list[PolicyRow] = []
    K, N, base = settings.seeds, settings.episodes, settings.seed
    extra: dict[str, Any] = {}

    def run(name: str, controllers: Sequence[Controller], exact=None, note=""):
        t0 = time.perf_counter()
        parts = [simulate(config, controllers[k], N, base, k) for k in range(K)]
        row = _row(name, parts, exact, note)
        rows.append(row)
        say(f"  {name}: {time.perf_counter() - t0:.1f} s")
        return row

    fixed = default_thresholds(config)
    if settings.deep and config.n_machines == 1 and config != load_config("single"):
        raise ConfigError("the dqn and ppo rows train on the registered default environment; drop --deep or the overrides")
    if config.n_machines == 1:
        model = build_model(config)
        pol_opt, res = optimal_policy(config)
        v_opt = exact_start_value(model, pol_opt)
        extra.update(optimal_value=v_opt, vi_iterations=res.iterations, vi_converged=res.converged, n_states=model.mdp.n_states)
        run("corrective", [corrective_controller(config)] * K, exact_start_value(model, tabulate(model, None)))
        run("preventive", [preventive_controller(config, fixed)] * K, exact_start_value(model, tabulate(model, fixed)),
            note=f"thresholds {_fmt_th(fixed)}")
        best = search_thresholds(config)
        run("preventive-best", [preventive_controller(config, best.thresholds)] * K, best.value,
            note=f"thresholds {_fmt_th(best.thresholds)} (best of {best.evaluated} on the model)")
        run("random", [random_controller(config)] * K, exact_start_value(model, random_policy_matrix(model)),
            note="uniform over valid actions")
        run("optimal", [tabular_controller(model, pol_opt)] * K, v_opt,
            note=f"value iteration, {res.iterations} sweeps, {model.mdp.n_states} states")
        if settings.learners:
            for name, algo, tab in learners.single_learners(config, settings.train_episodes, settings.seed):
                res_l = learners.learn_tabular(algo, model.mdp, tab, K)
                policies = [np.argmax(res_l.Q_per_seed[k], axis=1) for k in range(K)]
                exact = float(np.mean([exact_start_value(model, p) for p in policies]))
                run(name, [tabular_controller(model, p) for p in policies], exact,
                    note=f"{settings.train_episodes} episodes on the model ({res_l.path} path, "
                    f"{res_l.steps_per_second / 1e6:.1f} M steps/s)")
        if settings.deep:
            for name in ("dqn", "ppo"):
                t0 = time.perf_counter()
                acts = [learners.train_deep(name, config, settings.deep_steps, base + k) for k in range(K)]
                policies = [learners.deep_table(model, act) for act in acts]
                exact = float(np.mean([exact_start_value(model, p) for p in policies]))
                run(name, [learners.deep_controller(act) for act in acts], exact,
                    note=f"{settings.deep_steps} steps in the simulator, vector observation "
                    f"({time.perf_counter() - t0:.0f} s with evaluation)")
        for row in rows:
            if row.exact_return is not None:
                row.fraction_of_optimum = row.exact_return / v_opt
    else:
        if settings.deep:
            raise ConfigError("the dqn and ppo rows are for one machine (MultiMaintenance-v0 has no deep rows yet)")
        run("corrective", [corrective_controller(config)] * K)
        run("preventive", [preventive_controller(config, fixed)] * K, note=f"thresholds {_fmt_th(fixed)}")
        best_th, n_tried, n_eps = search_thresholds_by_simulation(config, seed=base)
        run("preventive-best", [preventive_controller(config, best_th)] * K,
            note=f"thresholds {_fmt_th(best_th)} (best of {n_tried} by simulation, {n_eps} episodes each, other seeds)")
        run("random", [random_controller(config)] * K, note="uniform over each machine's valid actions")
        if settings.learners:
            from bellmanrl.maintenance.iql import IQLConfig, greedy_controller, train_iql

            iql_cfg = IQLConfig(episodes=settings.train_episodes)
            t0 = time.perf_counter()
            tables = [train_iql(config, iql_cfg, seed=base + k) for k in range(K)]
            steps = K * settings.train_episodes * config.horizon
            run("iql", [greedy_controller(config, t) for t in tables],
                note=f"independent Q-learners, {settings.train_episodes} episodes "
                f"({steps / (time.perf_counter() - t0):,.0f} steps/s)")
            res_c = learners.learn_central(config, settings.train_episodes, K, settings.seed)
            run("central-q-learning", [learners.central_controller(config, res_c, k) for k in range(K)],
                note=f"one Q-learner on the joint action (CentralizedMaintenanceEnv), {settings.train_episodes} "
                f"episodes ({res_c.path} path, {res_c.steps_per_second:,.0f} steps/s, {len(res_c.states):,} states seen)")
    return {
        "env": "bellmanrl/Maintenance-v0" if config.n_machines == 1 else "bellmanrl/MultiMaintenance-v0",
        "gamma": config.gamma,
        "horizon": config.horizon,
        "n_machines": config.n_machines,
        "episodes": N,
        "seeds": K,
        "train_episodes": settings.train_episodes,
        "wall_seconds": time.perf_counter() - t_start,
        "rows": [r.to_dict() for r in rows],
        **extra,
    }


def _fmt_th(th) -> str:
    return "(" + ", ".join("never" if x >= 1e8 else f"{x:g}" for x in th) + ")"


#: The former name of :func:`compare_policies` (``compare`` alone now means
#: :func:`bellmanrl.experiments.compare.compare`, the algorithms-by-seeds study); kept for one release.
compare = renamed(compare_policies, "bellmanrl.maintenance.compare.compare")
