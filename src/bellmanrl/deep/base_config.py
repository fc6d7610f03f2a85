"""The config fields every deep algorithm shares: the environment, the budget, the seed, the device.

:class:`~bellmanrl.deep.q_config.QConfig` (DQN and its relatives) and
:class:`~bellmanrl.deep.pg_config.PGConfig` (the policy gradients) build on it; each declares
the hyperparameters of its family, with Stable-Baselines3's names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from bellmanrl.validation import Validated


@dataclass(frozen=True)
class DeepConfig(Validated):
    """Fields every deep algorithm's Config starts with (the registry's protocol needs them)."""

    env_id: str = "CartPole-v1"
    """Gymnasium environment id (any id the one door resolves, ``module:Env-vN`` too)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the environment (``--env-kwarg k=v``)."""
    gym_packages: tuple[str, ...] = ()
    """Modules imported before the environment is made: they register it (``--gym-packages``)."""
    total_timesteps: int = 100_000
    """Environment steps to train for, summed over all environments."""
    seed: int = 0
    """The one seed: environments, exploration, replay, network init and noise derive from it."""
    device: str = "cpu"
    """Torch device, ``cpu`` or ``cuda``."""
    n_envs: int = 1
    """Environments stepped together (a vector step adds ``n_envs`` transitions)."""

    def __post_init__(self):
        need = self.need
        need(isinstance(self.env_id, str) and self.env_id != "", "env_id must be a non-empty string")
        need(self.total_timesteps >= 1, f"total_timesteps must be >= 1, got {self.total_timesteps}")
        need(self.device in ("cpu", "cuda") or self.device.startswith("cuda:"),
             f"device must be cpu or cuda, got {self.device!r}")
        need(self.n_envs >= 1, f"n_envs must be >= 1, got {self.n_envs}")
