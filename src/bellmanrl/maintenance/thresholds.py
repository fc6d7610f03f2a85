"""The best age thresholds of the preventive policy: searched on the exact model, or by simulation.

One machine has an exact model, so every threshold combination is scored by its exact value
:func:`~bellmanrl.maintenance.policies.exact_start_value` (:func:`search_thresholds`). Several
machines have none, and candidates are scored on simulated episodes that the comparison
itself never plays (:func:`search_thresholds_by_simulation`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from bellmanrl.maintenance.config import MaintenanceConfig
from bellmanrl.maintenance.model import build_model
from bellmanrl.maintenance.policies import NEVER, exact_start_value, preventive_controller, tabulate
from bellmanrl.maintenance.simulation import simulate

__all__ = ["ThresholdSearch", "search_thresholds", "search_thresholds_by_simulation"]


@dataclass(frozen=True)
class ThresholdSearch:
    """The best per-component age thresholds found by exhaustive search on the exact model."""

    thresholds: tuple[float, ...]
    value: float
    evaluated: int


@lru_cache(maxsize=8)
def search_thresholds(config: MaintenanceConfig) -> ThresholdSearch:
    """Try every threshold ``1..ceil(2 * scale)`` (and "never") per component; keep the best ``v(s_0)``.

    Thresholds beyond twice the scale are not tried: by then the component has failed with
    probability ``1 - exp(-2 ** shape)`` (98 % for shape 2), which is what "never" stands for.
    """
    model = build_model(config)
    grids = [list(range(1, int(math.ceil(2 * c.scale)) + 1)) + [NEVER] for c in config.components]
    best, best_v, n = None, -math.inf, 0
    for combo in np.array(np.meshgrid(*grids, indexing="ij")).reshape(len(grids), -1).T:
        v = exact_start_value(model, tabulate(model, tuple(combo)))
        n += 1
        if v > best_v + 1e-12:
            best, best_v = tuple(float(x) for x in combo), v
    return ThresholdSearch(best, best_v, n)


def search_thresholds_by_simulation(config: MaintenanceConfig, seed: int = 0, episodes: int = 10):
    """Best per-component thresholds ``1..scale`` by mean discounted return in simulation (several machines).

    With several machines there is no exact model to search on (one machine searches the
    model: :func:`search_thresholds`); every candidate plays
    the same ``episodes`` episodes, drawn from a seed stream (``seed + 10**6``) that the
    comparison's own episodes never use, so the winner is not scored on the episodes that
    chose it. Returns ``(thresholds, candidates tried, episodes each)``.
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
