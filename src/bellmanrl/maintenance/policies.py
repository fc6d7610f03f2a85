"""Maintenance policies: corrective, preventive age thresholds, random, the exact optimum, learned.

A *controller* maps the machines' local observations to one action per machine:
``controller(observations, system, rng) -> list[int]``, where ``observations[m]`` is
:meth:`MaintenanceSystem.observation(m) <bellmanrl.maintenance.dynamics.MaintenanceSystem.observation>`.
The comparison (:mod:`bellmanrl.maintenance.compare`) runs every policy through the same
simulator with the same seeds.

Heuristics act as a dispatcher when machines share technicians: machines in index order,
each taking the fastest free technician nobody has taken yet this step, so they never lose
a step to a conflict. Learned decentralized agents get no such help.

For one machine every deterministic heuristic is also tabulated over the exact model's
states (:func:`tabulate`), so its discounted value is computed exactly
(:func:`exact_start_value`) and the best age thresholds are found by exhaustive search on
the model (:mod:`bellmanrl.maintenance.thresholds`), not by noisy simulation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np

from bellmanrl.maintenance.config import MaintenanceConfig
from bellmanrl.maintenance.dynamics import MaintenanceSystem
from bellmanrl.maintenance.model import MaintenanceModel, build_model
from bellmanrl.planning import policy_value

__all__ = [
    "Controller",
    "corrective_controller",
    "exact_start_value",
    "greedy_q_controller",
    "local_choice",
    "optimal_policy",
    "preventive_controller",
    "random_controller",
    "tabular_controller",
    "tabulate",
]

Controller = Callable[[list[tuple[int, ...]], MaintenanceSystem, np.random.Generator], list[int]]

#: A threshold meaning "never maintain this component before it fails".
NEVER = 10**9


def _fields(obs: Sequence[int], cfg: MaintenanceConfig):
    """``(g, w, l, k)`` of a local observation ``(z_1..z_M, g.., w.., l.., e, k)``."""
    M, T, C = cfg.n_machines, cfg.n_technicians, cfg.n_components
    g = obs[M : M + T]
    w = obs[M + T : M + T + C]
    l = obs[M + T + C : M + T + 2 * C]
    return g, w, l, obs[-1]


def local_choice(
    obs: Sequence[int], cfg: MaintenanceConfig, thresholds: Sequence[float] | None, taken: set[int] = frozenset()
) -> int:
    """The heuristic action of one machine: repair a failed component, else maintain a worn one.

    A broken-down machine gets its first failed component repaired; a working machine with
    ``thresholds`` gets the component whose age is furthest past its threshold (largest
    ``age / threshold`` among those with ``age >= threshold``) maintained. The technician is
    the free one (not busy, not in ``taken``) with the shortest duration for that job, lowest
    index on ties. ``thresholds=None`` is the corrective policy. Returns 0 when nothing is due
    or nobody is free.
    """
    g, w, l, k = _fields(obs, cfg)
    if k:  # already being serviced
        return 0
    if any(w):
        c = w.index(1)
        table = cfg.corrective
    elif thresholds is not None:
        due = [(l[c] / thresholds[c], -c) for c in range(cfg.n_components) if l[c] >= thresholds[c]]
        if not due:
            return 0
        c = -max(due)[1]
        table = cfg.repair_times
    else:
        return 0
    free = [t for t in range(cfg.n_technicians) if not g[t] and t not in taken]
    if not free:
        return 0
    t = min(free, key=lambda t: (table[t][c], t))
    return cfg.action(t, c)


def _dispatch(observations, cfg: MaintenanceConfig, thresholds) -> list[int]:
    taken: set[int] = set()
    actions = []
    for obs in observations:
        a = local_choice(obs, cfg, thresholds, taken)
        if a:
            taken.add(cfg.decode_action(a)[0])
        actions.append(a)
    return actions


def corrective_controller(cfg: MaintenanceConfig) -> Controller:
    """Repair only after a breakdown (the fastest free technician), never maintain."""
    return lambda observations, system, rng: _dispatch(observations, cfg, None)


def preventive_controller(cfg: MaintenanceConfig, thresholds: Sequence[float]) -> Controller:
    """Maintain a component once its age reaches its threshold; repair after breakdowns."""
    th = tuple(float(x) for x in thresholds)
    return lambda observations, system, rng: _dispatch(observations, cfg, th)


def random_controller(cfg: MaintenanceConfig) -> Controller:
    """Each machine picks uniformly among its currently valid actions (the action mask)."""

    def act(observations, system, rng):
        out = []
        for m in range(len(observations)):
            valid = np.flatnonzero(system.action_mask(m))
            out.append(int(valid[int(rng.integers(valid.size))]))
        return out

    return act


def tabular_controller(model: MaintenanceModel, policy: np.ndarray) -> Controller:
    """One machine following a deterministic policy over the exact model's states."""
    index, pol = model.index, np.asarray(policy, dtype=np.int64)
    return lambda observations, system, rng: [int(pol[index[observations[0]]])]


def greedy_q_controller(tables: Sequence[dict], n_actions: int) -> Controller:
    """Machines acting greedily on their own Q tables ``{observation: q_row}`` (unseen: wait)."""

    def act(observations, system, rng):
        out = []
        for m, obs in enumerate(observations):
            row = tables[m].get(obs)
            out.append(int(np.argmax(row)) if row is not None else 0)
        return out

    return act


# ---------------------------------------------------------------------- exact values (one machine)
def tabulate(model: MaintenanceModel, thresholds: Sequence[float] | None) -> np.ndarray:
    """The heuristic :func:`local_choice` as an ``(S,)`` action array over the model's states.

    Vectorized over states (the threshold search calls it hundreds of times); a test checks
    it against :func:`local_choice` state by state.
    """
    cfg = model.config
    keys = _state_array(model)
    C, T = cfg.n_components, cfg.n_technicians
    w, l, k = keys[:, 1 + T : 1 + T + C], keys[:, 1 + T + C : 1 + T + 2 * C], keys[:, -1]
    out = _corrective_table(model).copy()
    if thresholds is None:
        return out
    th = np.asarray(thresholds, dtype=np.float64)
    ratio = np.where(l >= th, l / th, -np.inf)
    c = np.argmax(ratio, axis=1)  # first maximum: lowest component index on ties
    due = np.isfinite(ratio[np.arange(len(c)), c]) & (k == 0) & ~w.any(axis=1)
    tech = np.array([min(range(T), key=lambda t: (cfg.repair_times[t][j], t)) for j in range(C)])
    out[due] = 1 + tech[c[due]] * C + c[due]
    return out


@lru_cache(maxsize=8)
def _state_array(model: MaintenanceModel) -> np.ndarray:
    return np.array(model.states, dtype=np.int64)


@lru_cache(maxsize=8)
def _corrective_table(model: MaintenanceModel) -> np.ndarray:
    cfg = model.config
    return np.array([local_choice(key, cfg, None) for key in model.states], dtype=np.int64)


def random_policy_matrix(model: MaintenanceModel) -> np.ndarray:
    """``(S, A)`` probabilities of the random controller (uniform over valid actions)."""
    cfg, S = model.config, model.mdp.n_states
    pi = np.zeros((S, cfg.n_actions))
    for s, key in enumerate(model.states):
        _, w, _, k = _fields(key, cfg)
        valid = [0] + ([] if k else [a for a in range(1, cfg.n_actions) if not any(w) or w[cfg.decode_action(a)[1]]])
        pi[s, valid] = 1.0 / len(valid)
    return pi


def exact_start_value(model: MaintenanceModel, policy: np.ndarray) -> float:
    """The discounted value ``v_pi(s_0)`` of a policy from the all-new start, solved exactly.

    :func:`bellmanrl.planning.policy_value` from state 0: only the states the policy reaches
    from ``s_0`` enter the linear system, which makes threshold searches fast (a threshold
    policy reaches a few hundred of the model's states).
    """
    return policy_value(model.mdp, policy, start=0)


@lru_cache(maxsize=8)
def optimal_policy(config: MaintenanceConfig, epsilon: float = 1e-6):
    """The exact optimum of one machine by value iteration: ``(policy, SolverResult)``."""
    from bellmanrl.planning import value_iteration

    res = value_iteration(build_model(config).mdp, epsilon=epsilon)
    return res.policy, res


def default_thresholds(config: MaintenanceConfig) -> tuple[float, ...]:
    """The fixed thresholds of the ``preventive`` row: half the Weibull scale, rounded (2 and 4 steps)."""
    return tuple(float(max(1, round(c.scale / 2))) for c in config.components)
