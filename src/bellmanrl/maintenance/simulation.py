"""Play maintenance policies in the Weibull simulator and score every episode.

Every policy runs :class:`~bellmanrl.maintenance.dynamics.MaintenanceSystem` (the very object
the environments step) from the all-new state for ``horizon`` steps. Episode ``i`` of seed
index ``k`` draws its failures from ``default_rng([seed, k, i])`` for every policy (common
random numbers), so differences between policies come from the policies, not from luck.

Scores per episode: the plain sum of rewards, the discounted return ``sum_t gamma^t r_t`` (the
objective), the share of machine-steps working, breakdowns, planned maintenances, invalid
actions, and the realized ``1 - eta`` of every planned maintenance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bellmanrl.maintenance.config import MaintenanceConfig
from bellmanrl.maintenance.dynamics import MaintenanceSystem
from bellmanrl.maintenance.policies import Controller

__all__ = ["EpisodeStats", "SimulationStats", "simulate"]


@dataclass
class SimulationStats:
    """Per-episode statistics of one policy, ``(n_episodes,)`` arrays plus the realized ``1 - eta`` values.

    (Called ``EpisodeStats`` before; that name now means only the deep learners' running episode
    tracker, :class:`bellmanrl.deep.envs.EpisodeStats`. The old name stays an alias for one release.)
    """

    reward: np.ndarray
    discounted: np.ndarray
    working: np.ndarray
    breakdowns: np.ndarray
    maintenances: np.ndarray
    one_minus_eta: list[float] = field(default_factory=list)
    invalid: np.ndarray | None = None


#: The former name of :class:`SimulationStats` (kept for one release).
EpisodeStats = SimulationStats


def simulate(
    config: MaintenanceConfig, controller: Controller, episodes: int, seed: int = 0, seed_index: int = 0
) -> SimulationStats:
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
    return SimulationStats(out["reward"], out["discounted"], out["working"], out["breakdowns"], out["maintenances"], etas, out["invalid"])
