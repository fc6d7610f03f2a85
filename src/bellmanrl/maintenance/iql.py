"""Independent Q-learners: one Q table per machine, each on its own local observation.

Each machine's agent treats the others as part of the environment (Tan 1993, "Multi-agent
reinforcement learning: independent vs. cooperative agents"): it sees its local observation
``(z_1..z_M, g_1..g_T, w.., l.., e_m, k_m)``, picks among its valid actions
(``info["action_mask"]``) epsilon-greedily and applies the one-step Q-learning update
(:func:`bellmanrl.tabular.q_learning_update`) to its own reward. The episode's time limit
truncates: the last step bootstraps like every other (the problem never terminates).
Agents learn to avoid claiming a technician another machine takes (which costs -2) only
from experience; nothing coordinates them.
"""

from __future__ import annotations

import warnings
from dataclasses import InitVar, dataclass, fields
from typing import ClassVar

import numpy as np

from bellmanrl.maintenance.config import MaintenanceConfig
from bellmanrl.maintenance.dynamics import MaintenanceSystem
from bellmanrl.tabular.updates import q_learning_update
from bellmanrl.validation import Validated

__all__ = ["IQLConfig", "greedy_controller", "train_iql"]


@dataclass(frozen=True)
class IQLConfig(Validated):
    """Hyperparameters of independent Q-learning."""

    #: Training episodes (of the config's horizon).
    episodes: int = 1000
    #: Constant step size in (0, 1].
    alpha: float = 0.1
    #: Start value of epsilon.
    epsilon: float = 1.0
    #: Floor of epsilon.
    epsilon_min: float = 0.05
    #: Share of the episodes over which epsilon decays exponentially to its floor (the deep
    #: learners' and SB3's name for the same hyperparameter).
    exploration_fraction: float = 0.8
    #: Discount; None takes the maintenance config's gamma.
    gamma: float | None = None
    #: The former name of ``exploration_fraction``: read with a DeprecationWarning for one release.
    decay_fraction: InitVar[float | None] = None

    RENAMED_FIELDS: ClassVar[dict[str, str]] = {"decay_fraction": "exploration_fraction"}

    def __post_init__(self, decay_fraction: float | None) -> None:
        need = self.need
        if decay_fraction is not None:
            default = next(f.default for f in fields(self) if f.name == "exploration_fraction")
            need(self.exploration_fraction == default,
                 "config field 'decay_fraction' is the old name of 'exploration_fraction'; give only 'exploration_fraction'")
            warnings.warn("IQLConfig field 'decay_fraction' is now called 'exploration_fraction'; the old name "
                          "will stop working in the next release", DeprecationWarning, stacklevel=3)
            object.__setattr__(self, "exploration_fraction", decay_fraction)
        need(not isinstance(self.episodes, bool) and isinstance(self.episodes, int) and self.episodes >= 1,
             f"episodes must be a whole number >= 1, got {self.episodes!r}")
        need(0.0 < self.alpha <= 1.0, f"alpha must lie in (0, 1], got {self.alpha}")
        need(0.0 <= self.epsilon_min <= self.epsilon <= 1.0,
             f"need 0 <= epsilon_min <= epsilon <= 1, got {self.epsilon_min} and {self.epsilon}")
        need(0.0 < self.exploration_fraction <= 1.0,
             f"exploration_fraction must lie in (0, 1], got {self.exploration_fraction}")
        need(self.gamma is None or 0.0 <= self.gamma < 1.0, f"gamma must lie in [0, 1), got {self.gamma}")


def train_iql(config: MaintenanceConfig, iql: IQLConfig | None = None, seed: int = 0) -> list[dict]:
    """Train one Q table per machine in the simulator; return the tables ``{observation: q_row}``."""
    iql = iql or IQLConfig()
    rng = np.random.default_rng(seed)
    system = MaintenanceSystem(config)
    M, A, H = config.n_machines, config.n_actions, config.horizon
    gamma = config.gamma if iql.gamma is None else iql.gamma
    span = max(1, int(iql.exploration_fraction * iql.episodes))
    decay = (iql.epsilon_min / iql.epsilon) ** (1.0 / span) if iql.epsilon > 0 and iql.epsilon_min > 0 else 0.0
    tables: list[dict] = [dict() for _ in range(M)]

    def row_of(m: int, obs) -> np.ndarray:
        row = tables[m].get(obs)
        if row is None:
            row = tables[m][obs] = np.zeros(A)
        return row

    eps = iql.epsilon
    for _ in range(iql.episodes):
        system.reset(rng)
        obs = [system.observation(m) for m in range(M)]
        valid = [np.flatnonzero(system.action_mask(m)) for m in range(M)]
        for _ in range(H):
            actions = []
            for m in range(M):
                if rng.random() < eps:
                    actions.append(int(valid[m][int(rng.integers(valid[m].size))]))
                else:
                    q = row_of(m, obs[m])[valid[m]]
                    actions.append(int(valid[m][int(np.argmax(q))]))
            events = system.step(actions, rng)
            obs2 = [system.observation(m) for m in range(M)]
            valid2 = [np.flatnonzero(system.action_mask(m)) for m in range(M)]
            for m in range(M):
                row, a = row_of(m, obs[m]), actions[m]
                row[a] = q_learning_update(row[a], events[m].reward, gamma, row_of(m, obs2[m])[valid2[m]], iql.alpha)
            obs, valid = obs2, valid2
        eps = max(iql.epsilon_min, eps * decay)
    return tables


def greedy_controller(config: MaintenanceConfig, tables: list[dict]):
    """Machines acting greedily on their own tables among their valid actions (unseen observation: wait)."""

    def act(observations, system, rng):
        out = []
        for m, obs in enumerate(observations):
            row = tables[m].get(obs)
            if row is None:
                out.append(0)
                continue
            valid = np.flatnonzero(system.action_mask(m))
            out.append(int(valid[int(np.argmax(row[valid]))]))
        return out

    return act
