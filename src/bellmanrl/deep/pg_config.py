"""The config fields every policy-gradient algorithm shares (REINFORCE, actor-critic, A2C, PPO),
and the check of the configs of seeds trained together.

Declared, documented and validated once, here, with Stable-Baselines3's names; each
algorithm's ``Config`` subclasses :class:`PGConfig`, adds its own fields and restates only the
defaults it changes (PPO's zoo ``gamma``, each algorithm's ``learning_rate``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from bellmanrl.deep.base_config import DeepConfig
from bellmanrl.errors import ConfigError


@dataclass(frozen=True)
class PGConfig(DeepConfig):
    """Fields every policy-gradient Config shares."""

    ALGO: ClassVar[str] = "policy-gradient"

    device: str = "cpu"
    """Only "cpu" is supported by this family."""
    n_envs: int = 8
    """Number of vectorized environments."""
    gamma: float = 0.99
    """Discount factor."""
    learning_rate: float = 1e-3
    """Adam (A2C: RMSprop) learning rate of the policy."""
    ent_coef: float = 0.0
    """Weight of the entropy bonus."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer sizes of the actor and of the critic."""
    activation: str = "tanh"
    """Activation of the hidden layers."""
    ortho_init: bool = True
    """Orthogonal initialization."""
    log_std_init: float = 0.0
    """Initial log standard deviation of the Gaussian policy (continuous actions)."""
    torch_threads: int | None = 1
    """torch intra-op threads (None: leave torch's choice)."""

    def __post_init__(self):
        super().__post_init__()
        need = self.need
        need(0.0 <= self.gamma <= 1.0, f"gamma must lie in [0, 1], got {self.gamma}")
        need(self.learning_rate > 0, f"learning_rate must be positive, got {self.learning_rate}")
        need(bool(self.hidden) and all(int(h) >= 1 for h in self.hidden),
             f"hidden must be a non-empty list of positive sizes, got {self.hidden}")
        need(not self.device.startswith("cuda"), "the policy-gradient algorithms run on the CPU only (their small "
                                                  "MLPs and per-step acting are faster there); use --device cpu")
        need(self.torch_threads is None or self.torch_threads >= 1,
             f"torch_threads must be >= 1, got {self.torch_threads}")
