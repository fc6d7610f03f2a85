"""The config fields every policy-gradient algorithm shares (REINFORCE, actor-critic, A2C, PPO),
and those of the two that learn from rollouts of ``n_steps`` (A2C, PPO).

Declared, documented and validated once, here, with Stable-Baselines3's names; each
algorithm's ``Config`` subclasses :class:`PGConfig` (A2C and PPO: :class:`RolloutConfig`, as
SB3's ``OnPolicyAlgorithm``), adds its own fields and restates only the defaults it changes
(PPO's zoo ``gamma``, each algorithm's ``learning_rate``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from bellmanrl.deep.base_config import DeepConfig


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


@dataclass(frozen=True)
class RolloutConfig(PGConfig):
    """Fields A2C and PPO share: they learn from rollouts of ``n_steps`` per environment with a
    critic (Stable-Baselines3's ``OnPolicyAlgorithm``)."""

    ALGO: ClassVar[str] = "rollout actor-critic"

    n_steps: int = 5
    """Steps per environment per rollout (rollout size = n_envs * n_steps)."""
    gae_lambda: float = 1.0
    """GAE parameter lambda (1.0 = Monte-Carlo within the rollout)."""
    lr_schedule: str = "constant"
    """"constant" or "linear" (anneal to 0 over total_timesteps)."""
    vf_coef: float = 0.5
    """Weight of the value loss."""
    max_grad_norm: float = 0.5
    """Global gradient-norm clip."""
    normalize_advantage: bool = False
    """Normalize the advantages of each update's batch."""
    optimizer_eps: float = 1e-5
    """Epsilon of the optimizer."""
    share_features_extractor: bool = True
    """Images: one Nature CNN feeds the policy and value heads (SB3's CnnPolicy); false: one CNN each."""

    #: Fields added later, with the value runs saved before them trained with (one CNN per head).
    ADDED_FIELDS: ClassVar[dict[str, object]] = {"share_features_extractor": False}

    def __post_init__(self):
        super().__post_init__()
        need = self.need
        need(self.n_steps >= 1, f"n_steps must be >= 1, got {self.n_steps}")
        need(0.0 <= self.gae_lambda <= 1.0, f"gae_lambda must lie in [0, 1], got {self.gae_lambda}")
        need(self.lr_schedule in ("constant", "linear"),
             f"lr_schedule must be 'constant' or 'linear', got {self.lr_schedule!r}")
        need(self.max_grad_norm > 0, f"max_grad_norm must be positive, got {self.max_grad_norm}")
        need(isinstance(self.share_features_extractor, bool),
             f"share_features_extractor must be true or false, got {self.share_features_extractor!r}")
