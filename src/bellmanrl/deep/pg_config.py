"""The config fields every policy-gradient algorithm shares (REINFORCE, actor-critic, A2C, PPO).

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


def check_seed_configs(configs: list, runs: list, resume_states: list | None) -> list:
    """Check the inputs of a ``train_seeds``: one config a seed, identical but for ``seed``, seeds
    distinct, one run (and one resume state or None) a config; return the resume states as a list."""
    import dataclasses

    if not configs:
        raise ConfigError("train_seeds needs at least one config")
    if len(runs) != len(configs):
        raise ConfigError(f"train_seeds got {len(configs)} configs but {len(runs)} runs")
    resume_states = list(resume_states) if resume_states is not None else [None] * len(configs)
    if len(resume_states) != len(configs):
        raise ConfigError(f"train_seeds got {len(configs)} configs but {len(resume_states)} resume states")
    base = dataclasses.replace(configs[0], seed=0)
    for c in configs[1:]:
        if type(c) is not type(configs[0]) or dataclasses.replace(c, seed=0) != base:
            raise ConfigError("the configs of seeds trained together must be identical except for seed")
    seeds = [c.seed for c in configs]
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"the seeds trained together must be distinct, got {seeds}")
    return resume_states
