"""Registers the predictive-maintenance environments.

``bellmanrl/Maintenance-v0`` goes into Gymnasium's registry (one machine, a
:class:`~bellmanrl.maintenance.env.MaintenanceEnv`); ``bellmanrl/MultiMaintenance-v0`` into
bellmanrl's table of parallel environments, built by
``bellmanrl.envs.make_parallel("bellmanrl/MultiMaintenance-v0", **kwargs)``.
``import bellmanrl`` imports this module (after :mod:`bellmanrl.envs`, which must not import it).
"""

from __future__ import annotations

from typing import Any

import gymnasium

from bellmanrl.envs.registry import register_env, register_parallel

__all__ = ["make_multi_maintenance"]

gymnasium.envs.registration.registry.pop("bellmanrl/Maintenance-v0", None)  # re-import in tests must not warn
gymnasium.register(
    id="bellmanrl/Maintenance-v0",
    entry_point="bellmanrl.maintenance.env:MaintenanceEnv",
    # The environment truncates itself after config.horizon steps (200 by default),
    # so the horizon follows the config instead of a fixed TimeLimit.
    max_episode_steps=None,
)

# The same environment with the vector observation, for deep agents that take an id only
# (register_env calls gymnasium.register and lists it with its own description).
register_env(
    "bellmanrl/MaintenanceVector-v0",
    "bellmanrl.maintenance.env:MaintenanceEnv",
    "Maintenance-v0 with the float32 vector observation, for deep agents (DQN, PPO)",
    kwargs={"obs_mode": "vector"},
)


def make_multi_maintenance(**kwargs: Any):
    """Build the multi-machine parallel environment (imported lazily: PettingZoo is an extra)."""
    from bellmanrl.maintenance.multi import MultiMaintenanceEnv

    return MultiMaintenanceEnv(**kwargs)


register_parallel(
    "bellmanrl/MultiMaintenance-v0",
    make_multi_maintenance,
    "Machines with Weibull-failing components sharing technicians, one agent per machine (PettingZoo)",
)
