"""The exact Markov decision process of the single-machine environment, over what the agent sees.

The simulator draws a hidden failure step ``f`` at each renewal. The agent sees only ages,
but for the Weibull law that is enough: given a component works at age ``l``, it fails in the
next step with the discretized hazard ``h(l)`` (:func:`~bellmanrl.maintenance.weibull.hazard`),
whatever happened before. So the observation ``(z, g, w, l, e, k)`` of
:meth:`MaintenanceSystem.observation` is a Markov state, and this module enumerates every
such state reachable from the all-new start and builds a :class:`~bellmanrl.mdp.TabularMDP`:

- **Ages are capped** at ``cap_c = ceil(scale * (-ln eps) ** (1 / shape))`` with
  ``eps = survival_eps = 1e-6``: a renewed component survives that long with probability at
  most ``eps``; ages at or beyond the cap are one state with hazard ``h(cap_c)``.
  (Defaults: caps 15 and 30 steps.)
- **Maintenance rewards are expected values**: a planned maintenance started at age ``l``
  earns ``E[1 - eta | f > l]`` per service step (the simulator pays the realized
  ``1 - eta``; both have the same expectation given what the agent knows).
- **Objective**: the discounted return ``E[sum_t gamma^t r_t]`` with the config's ``gamma``
  (0.95) from the all-new state. The simulator's 200-step episodes truncate a tail of weight
  ``gamma^200 < 4e-5``, so a policy's simulated discounted episode return estimates its model
  value; the comparison scores every policy on exactly this quantity.

The model's state index is also the simulator's ``obs_mode="discrete"`` observation, so a
policy or Q-table over model states runs unchanged in the environment.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import product

import numpy as np
import scipy.sparse as sp

from bellmanrl.errors import ConfigError
from bellmanrl.maintenance.config import MaintenanceConfig, load_config
from bellmanrl.maintenance.dynamics import BREAKDOWN, MAINTENANCE, WORKING, age_caps
from bellmanrl.maintenance.weibull import expected_one_minus_eta, hazard
from bellmanrl.mdp.model import TabularMDP

__all__ = ["MaintenanceModel", "build_model", "maintenance_mdp"]

State = tuple[int, ...]


@dataclass(frozen=True, eq=False)
class MaintenanceModel:
    """The exact model with the bookkeeping that maps observations to its states."""

    config: MaintenanceConfig
    mdp: TabularMDP
    #: Observation tuples in state order.
    states: tuple[State, ...]
    #: Observation tuple -> state index.
    index: dict
    caps: tuple[int, ...]

    def state_of(self, obs: State) -> int:
        """The state index of an observation tuple (ages capped as the simulator reports them)."""
        return self.index[tuple(obs)]

    def decode(self, s: int) -> dict:
        """The fields of state ``s``: ``z``, ``g``, ``w``, ``l``, ``e``, ``k`` (k = serviced component + 1)."""
        T, C = self.config.n_technicians, self.config.n_components
        key = self.states[s]
        return {"z": key[0], "g": key[1 : 1 + T], "w": key[1 + T : 1 + T + C], "l": key[1 + T + C : 1 + T + 2 * C], "e": key[-2], "k": key[-1]}


def maintenance_mdp(config: MaintenanceConfig | None = None, **overrides) -> TabularMDP:
    """The exact :class:`TabularMDP` of ``Maintenance-v0`` for a config (or the defaults plus overrides)."""
    return build_model(load_config(config, **overrides)).mdp


@lru_cache(maxsize=16)
def build_model(config: MaintenanceConfig) -> MaintenanceModel:
    """Enumerate the reachable observations of one machine and build its exact model (cached per config)."""
    if config.n_machines != 1:
        raise ConfigError(f"the exact model covers one machine; this config has n_machines={config.n_machines}")
    T, C = config.n_technicians, config.n_components
    caps = age_caps(config)
    comps = config.components
    haz = [hazard(np.arange(caps[c] + 1), comps[c].shape, comps[c].scale) for c in range(C)]
    value = [
        [expected_one_minus_eta(age, comps[c].shape, comps[c].scale) for age in range(caps[c] + 1)] for c in range(C)
    ]
    planned, corrective = config.repair_times, config.corrective
    bad = config.invalid_reward
    A = config.n_actions

    def make(w, l, tech, e, k) -> State:
        g = tuple(int(t == tech) for t in range(T)) if k else (0,) * T
        z = MAINTENANCE if k else (BREAKDOWN if any(w) else WORKING)
        return (z, *g, *w, *l, e, k)

    def renewed(w, l, c) -> State:
        w2, l2 = list(w), list(l)
        w2[c], l2[c] = 0, 0
        return make(tuple(w2), tuple(l2), -1, 0, 0)

    def service_step(w, l, tech, e, k) -> list[tuple[float, State, float]]:
        c = k - 1
        r = 0.0 if w[c] else value[c][l[c]]
        if e <= 1:
            return [(1.0, renewed(w, l, c), r)]
        return [(1.0, make(w, l, tech, e - 1, k), r)]

    def step(key: State, a: int) -> list[tuple[float, State, float]]:
        g, w, l = key[1 : 1 + T], key[1 + T : 1 + T + C], key[1 + T + C : 1 + T + 2 * C]
        e, k = key[-2], key[-1]
        tech = g.index(1) if k else -1
        invalid = False
        if a:
            t, c = config.decode_action(a)
            if k or (any(w) and not w[c]):
                invalid = True  # under maintenance (technician busy too), or a working part of a broken machine
            else:
                d = (corrective if w[c] else planned)[t][c]
                return service_step(w, l, t, d, c + 1)
        if k:
            out = service_step(w, l, tech, e, k)
        elif not any(w):
            out = []
            for fails in product((0, 1), repeat=C):
                p = 1.0
                for c in range(C):
                    h = float(haz[c][l[c]])
                    p *= h if fails[c] else 1.0 - h
                if p <= 0.0:
                    continue
                l2 = tuple(min(l[c] + 1, caps[c]) for c in range(C))
                out.append((p, make(tuple(fails), l2, -1, 0, 0), 0.0 if any(fails) else 1.0))
        else:
            out = [(1.0, key, 0.0)]
        if invalid:
            out = [(p, s2, bad) for p, s2, _ in out]
        return out

    start = make((0,) * C, (0,) * C, -1, 0, 0)
    index: dict[State, int] = {start: 0}
    states: list[State] = [start]
    rows, cols, probs, rewards = [], [], [], []
    i = 0
    while i < len(states):  # breadth-first over reachable observations
        key = states[i]
        for a in range(A):
            merged: dict[int, list[float]] = {}
            for p, s2, r in step(key, a):
                j = index.get(s2)
                if j is None:
                    j = index[s2] = len(states)
                    states.append(s2)
                acc = merged.setdefault(j, [0.0, 0.0])
                acc[0] += p
                acc[1] += p * r
            for j, (p, pr) in merged.items():
                rows.append(i * A + a)
                cols.append(j)
                probs.append(p)
                rewards.append(pr / p)
        i += 1
    S = len(states)
    P = sp.csr_matrix((probs, (rows, cols)), shape=(S * A, S))
    R = sp.csr_matrix((rewards, (rows, cols)), shape=(S * A, S))
    # Zero rewards vanish from a sparse R; TabularMDP reads missing entries as 0, which is right.
    initial = np.zeros(S)
    initial[0] = 1.0
    labels = [_label(key, T, C) for key in states]
    actions = ["wait"] + [f"T{t + 1}->{comps[c].name}" for t in range(T) for c in range(C)]
    mdp = TabularMDP(
        P, R, config.gamma, initial=initial, state_labels=labels, action_labels=actions, name="Maintenance-v0"
    )
    return MaintenanceModel(config, mdp, tuple(states), index, caps)


def _label(key: State, T: int, C: int) -> str:
    z = "WMB"[key[0]]
    w = "".join("x" if f else "o" for f in key[1 + T : 1 + T + C])
    ages = ",".join(str(a) for a in key[1 + T + C : 1 + T + 2 * C])
    g = "".join(str(x) for x in key[1 : 1 + T])
    return f"{z} g{g} w{w} l({ages}) e{key[-2]} k{key[-1]}"
