"""Compare maintenance policies on the same simulated episodes: the table of ``bellmanrl maintenance compare``.

Every policy runs the Weibull simulator (:class:`~bellmanrl.maintenance.dynamics.MaintenanceSystem`,
the very object the environments step) for ``seeds x episodes`` episodes of ``horizon`` steps
from the all-new state. Episode ``i`` of seed ``k`` draws its failures from the generator
``default_rng([seed, k, i])`` for every policy (common random numbers), so differences between
rows come from the policies, not from luck.

Scores
------
- ``return``: the discounted return ``sum_t gamma^t r_t`` of an episode -- **the objective**:
  what the exact optimum maximizes, what the learners learn (with the same ``gamma``), and
  what ``fraction`` (of the optimum's exact value) is measured on. One machine: ``exact`` is
  the policy's value ``v_pi(s_0)`` solved on the model, which the simulated mean estimates.
- ``reward``: the plain sum of the episode's rewards (the "mean episode reward" of the issue).
- ``availability`` (share of machine-steps working), ``breakdowns`` and planned
  ``maintenances`` per episode, and the mean realized ``1 - eta`` of planned maintenances.

Learned policies (Q-learning with epsilon decay, Q-learning with UCB exploration, SARSA) are
trained on the exact model (the compiled fast path of :func:`bellmanrl.tabular.learn`, one run
per seed) and then scored like everyone else in the simulator; seed ``k``'s greedy policy plays
seed ``k``'s episodes. With several machines, independent Q-learners (one table per machine,
on its local observation) are trained in the simulator itself.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from bellmanrl.errors import ConfigError
from bellmanrl.maintenance.config import MaintenanceConfig, load_config
from bellmanrl.maintenance.dynamics import MaintenanceSystem
from bellmanrl.maintenance.model import build_model
from bellmanrl.stats import t_half_width
from bellmanrl.maintenance.policies import (
    Controller,
    corrective_controller,
    default_thresholds,
    exact_start_value,
    optimal_policy,
    preventive_controller,
    random_controller,
    random_policy_matrix,
    search_thresholds,
    tabular_controller,
    tabulate,
)

__all__ = ["CompareSettings", "PolicyRow", "EpisodeStats", "compare", "format_table", "plot_rows", "simulate"]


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
class EpisodeStats:
    """Per-episode statistics of one policy, ``(n_episodes,)`` arrays plus the realized ``1 - eta`` values."""

    reward: np.ndarray
    discounted: np.ndarray
    working: np.ndarray
    breakdowns: np.ndarray
    maintenances: np.ndarray
    one_minus_eta: list[float] = field(default_factory=list)
    invalid: np.ndarray | None = None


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


# ---------------------------------------------------------------------- simulation
def simulate(
    config: MaintenanceConfig, controller: Controller, episodes: int, seed: int = 0, seed_index: int = 0
) -> EpisodeStats:
    """Play ``episodes`` episodes of ``controller``; episode ``i`` uses ``default_rng([seed, seed_index, i])``."""
    system = MaintenanceSystem(config)
    H, M, g = config.horizon, config.n_machines, config.gamma
    out = {k: np.zeros(episodes) for k in ("reward", "discounted", "working", "breakdowns", "maintenances", "invalid")}
    etas: list[float] = []
    for i in range(episodes):
        rng = np.random.default_rng([seed, seed_index, i])
        system.reset(rng)
        total = disc = 0.0
        work = brk = maint = bad = 0
        w = 1.0
        for _ in range(H):
            obs = [system.observation(m) for m in range(M)]
            events = system.step(controller(obs, system, rng), rng)
            r = 0.0
            for ev in events:
                r += ev.reward
                work += ev.working
                brk += ev.failures > 0
                bad += ev.invalid
                if ev.planned:
                    maint += 1
                    etas.append(ev.one_minus_eta)
            total += r
            disc += w * r
            w *= g
        out["reward"][i], out["discounted"][i], out["working"][i] = total, disc, work / (H * M)
        out["breakdowns"][i], out["maintenances"][i], out["invalid"][i] = brk, maint, bad
    return EpisodeStats(out["reward"], out["discounted"], out["working"], out["breakdowns"], out["maintenances"], etas, out["invalid"])


def _ci95(x: np.ndarray) -> float:
    """Half-width of the Student-t 95 % interval of the mean (NaN, printed as such, for one episode)."""
    return float(t_half_width(x)) if x.size > 1 else float("nan")


def _row(name: str, parts: Sequence[EpisodeStats], exact: float | None = None, note: str = "") -> PolicyRow:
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


# ---------------------------------------------------------------------- the comparison
def compare(config: MaintenanceConfig, settings: CompareSettings | None = None, echo=None) -> dict[str, Any]:
    """Run the comparison; return ``{"rows": [...], "env", "gamma", "horizon", "episodes", "seeds", ...}``.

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
        from bellmanrl.planning import evaluate_exact

        run("corrective", [corrective_controller(config)] * K, exact_start_value(model, tabulate(model, None)))
        run("preventive", [preventive_controller(config, fixed)] * K, exact_start_value(model, tabulate(model, fixed)),
            note=f"thresholds {_fmt_th(fixed)}")
        best = search_thresholds(config)
        run("preventive-best", [preventive_controller(config, best.thresholds)] * K, best.value,
            note=f"thresholds {_fmt_th(best.thresholds)} (best of {best.evaluated} on the model)")
        run("random", [random_controller(config)] * K, float(evaluate_exact(model.mdp, random_policy_matrix(model))[0]),
            note="uniform over valid actions")
        run("optimal", [tabular_controller(model, pol_opt)] * K, v_opt,
            note=f"value iteration, {res.iterations} sweeps, {model.mdp.n_states} states")
        if settings.learners:
            for name, algo, tab in _single_learners(config, settings):
                res_l = _learn(algo, model.mdp, tab, settings)
                policies = [np.argmax(res_l.Q_per_seed[k], axis=1) for k in range(K)]
                exact = float(np.mean([exact_start_value(model, p) for p in policies]))
                run(name, [tabular_controller(model, p) for p in policies], exact,
                    note=f"{settings.train_episodes} episodes on the model ({res_l.path} path, "
                    f"{res_l.steps_per_second / 1e6:.1f} M steps/s)")
        if settings.deep:
            for name in ("dqn", "ppo"):
                t0 = time.perf_counter()
                acts = [_train_deep(name, config, settings, base + k) for k in range(K)]
                policies = [_deep_table(model, act) for act in acts]
                exact = float(np.mean([exact_start_value(model, p) for p in policies]))
                run(name, [_deep_controller(act) for act in acts], exact,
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
            res_c = _learn_central(config, settings)
            run("central-q-learning", [_central_controller(config, res_c, k) for k in range(K)],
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


def search_thresholds_by_simulation(config: MaintenanceConfig, seed: int = 0, episodes: int = 10):
    """Best per-component thresholds ``1..scale`` by mean discounted return in simulation (several machines).

    With several machines there is no exact model to search on; every candidate plays the same
    ``episodes`` episodes, drawn from a seed stream (``seed + 10**6``) that the comparison's
    own episodes never use, so the winner is not scored on the episodes that chose it.
    """
    grids = [list(range(1, int(math.ceil(c.scale)) + 1)) for c in config.components]
    best, best_v, n = None, -math.inf, 0
    for combo in np.array(np.meshgrid(*grids, indexing="ij")).reshape(len(grids), -1).T:
        th = tuple(float(x) for x in combo)
        v = float(simulate(config, preventive_controller(config, th), episodes, seed + 10**6).discounted.mean())
        n += 1
        if v > best_v:
            best, best_v = th, v
    return best, n, episodes


def _single_learners(config: MaintenanceConfig, settings: CompareSettings):
    """The tabular learners of the one-machine table and their hyperparameters."""
    from bellmanrl.tabular import TabularConfig

    E = settings.train_episodes
    decay = 0.05 ** (1.0 / max(1, int(0.8 * E)))  # epsilon 1 -> 0.05 over 80 % of the run
    common = dict(episodes=E, alpha=0.1, gamma=config.gamma, max_steps=config.horizon, seed=settings.seed)
    eps = TabularConfig(epsilon=1.0, epsilon_decay=decay, epsilon_min=0.05, **common)
    ucb = TabularConfig(exploration="ucb", ucb_c=1.0, **common)
    return [("q-learning", "q-learning", eps), ("q-learning-ucb", "q-learning", ucb), ("sarsa", "sarsa", eps)]


def _learn_central(config: MaintenanceConfig, settings: CompareSettings):
    """Q-learning with epsilon decay on the centralized wrapper (generic path, action masks)."""
    from bellmanrl.maintenance.multi import CentralizedMaintenanceEnv
    from bellmanrl.tabular import TabularConfig, learn

    E = settings.train_episodes
    tab = TabularConfig(episodes=E, alpha=0.1, gamma=config.gamma, epsilon=1.0,
                        epsilon_decay=0.05 ** (1.0 / max(1, int(0.8 * E))), epsilon_min=0.05,
                        max_steps=config.horizon, use_action_mask=True, seed=settings.seed)
    return learn("q-learning", lambda: CentralizedMaintenanceEnv(config), tab, seeds=settings.seeds, path="generic")


def _central_controller(config: MaintenanceConfig, res, k: int) -> Controller:
    """Seed ``k``'s greedy joint policy, among valid joint actions (unseen observation: all wait)."""
    from bellmanrl.maintenance.multi import CentralizedMaintenanceEnv

    helper = CentralizedMaintenanceEnv(config)
    index = {s: i for i, s in enumerate(res.states)}
    Q = res.Q_per_seed[k]

    def control(observations, system, rng):
        i = index.get(helper.observe(system))
        if i is None:
            return [0] * system.M
        valid = np.flatnonzero(helper.joint_mask(system))
        return helper.split_action(int(valid[int(np.argmax(Q[i][valid]))]))

    return control


def _learn(algo, mdp, tab, settings: CompareSettings):
    from bellmanrl.tabular import learn

    return learn(algo, mdp, tab, seeds=settings.seeds, path="auto")


def _train_deep(name: str, config: MaintenanceConfig, settings: CompareSettings, seed: int):
    """Train DQN or PPO (bellmanrl.deep) on ``MaintenanceVector-v0``; return ``act(obs_batch, deterministic)``."""
    import importlib

    mod = importlib.import_module(f"bellmanrl.deep.{name}")
    extra = (
        dict(learning_starts=1000, target_update_interval=1000, exploration_fraction=0.3, learning_rate=5e-4)
        if name == "dqn"
        else {}
    )
    cfg = mod.Config(env_id="bellmanrl/MaintenanceVector-v0", total_timesteps=settings.deep_steps, seed=seed,
                     gamma=config.gamma, **extra)
    result = mod.train(cfg)
    return mod.make_policy(result.state, cfg)


def _deep_table(model, act) -> np.ndarray:
    """A deep policy's greedy action in every model state (one batched forward pass)."""
    obs = np.asarray(model.states, dtype=np.float32)
    return np.asarray(act(obs, True), dtype=np.int64).reshape(-1)


def _deep_controller(act) -> Controller:
    def control(observations, system, rng):
        return [int(np.asarray(act(np.asarray(observations[0], dtype=np.float32)[None], True)).reshape(-1)[0])]

    return control


def _fmt_th(th) -> str:
    return "(" + ", ".join("never" if x >= 1e8 else f"{x:g}" for x in th) + ")"


# ---------------------------------------------------------------------- output
def format_table(result: dict[str, Any]) -> str:
    """The comparison as an aligned text table."""
    single = result["n_machines"] == 1
    width = max([16] + [len(r["policy"]) for r in result["rows"]])
    head = f"{'policy':{width}s} {'return (95% CI)':>18s}"
    if single:
        head += f" {'exact':>7s} {'of opt':>6s}"
    head += f" {'reward (95% CI)':>18s} {'avail':>6s} {'breakd':>6s} {'maint':>6s} {'1-eta':>6s} {'invalid':>7s}"
    lines = [
        f"{result['env']}: {result['seeds']} seed(s) x {result['episodes']} episodes of {result['horizon']} steps; "
        f"return = sum gamma^t r_t with gamma = {result['gamma']} (the objective)",
        head,
        "-" * len(head),
    ]
    for r in result["rows"]:
        line = f"{r['policy']:{width}s} {r['mean_return']:8.3f} +- {r['return_ci95']:6.3f}"
        if single:
            ex = "" if r["exact_return"] is None else f"{r['exact_return']:.3f}"
            fr = "" if r["fraction_of_optimum"] is None else f"{100 * r['fraction_of_optimum']:.1f}%"
            line += f" {ex:>7s} {fr:>6s}"
        eta = "-" if r["mean_one_minus_eta"] is None else f"{r['mean_one_minus_eta']:.3f}"
        line += (
            f" {r['mean_reward']:8.2f} +- {r['ci95']:6.2f} {r['availability']:6.3f} {r['breakdowns']:6.1f}"
            f" {r['maintenances']:6.1f} {eta:>6s} {r['invalid_actions']:7.1f}"
        )
        lines.append(line)
    notes = [f"  {r['policy']}: {r['note']}" for r in result["rows"] if r.get("note")]
    if notes:
        lines += ["notes:"] + notes
    if single:
        lines.append(f"optimum v*(s0) = {result['optimal_value']:.4f} on the exact model ({result['n_states']} states)")
    return "\n".join(lines)


def plot_rows(result: dict[str, Any], path) -> None:
    """Bar chart of the discounted return (95% CI) and availability per policy."""
    from matplotlib.figure import Figure  # no pyplot: no global backend state

    rows = result["rows"]
    names = [r["policy"] for r in rows]
    fig = Figure(figsize=(11, 4))
    axes = fig.subplots(1, 2)
    y = np.arange(len(rows))
    axes[0].barh(y, [r["mean_return"] for r in rows], xerr=[r["return_ci95"] for r in rows], color="tab:blue", alpha=0.8)
    if result["n_machines"] == 1:
        axes[0].axvline(result["optimal_value"], color="k", ls="--", lw=1, label="exact optimum")
        axes[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), frameon=False, fontsize=9)
    axes[0].set_yticks(y, names)
    axes[0].invert_yaxis()
    axes[0].set_xlabel(f"discounted return (gamma = {result['gamma']}), 95% CI")
    axes[1].barh(y, [r["availability"] for r in rows], color="tab:green", alpha=0.8)
    axes[1].set_yticks(y, names)
    axes[1].invert_yaxis()
    axes[1].set_xlim(0, 1)
    axes[1].set_xlabel("availability (share of machine-steps working)")
    fig.suptitle(f"{result['env']}: policies compared on the same {result['seeds']} x {result['episodes']} episodes")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
