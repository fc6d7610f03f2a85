"""The config fields DQN and its relatives (C51, QR-DQN, Rainbow) share, and their exploration rate.

One name, one meaning: ``learning_rate``, ``target_update_interval``, ``exploration_fraction`` ...
are declared and validated once, here, with Stable-Baselines3's names, so that an
rl-baselines3-zoo table means the same to every Q learner. Each algorithm's Config subclasses
:class:`QConfig` and adds its own fields (DQN's loss, C51's support, Rainbow's noise).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from bellmanrl.deep.base_config import DeepConfig
from bellmanrl.deep.networks import ACTIVATIONS
from bellmanrl.deep.value_targets import exponential_schedule, linear_schedule

#: The exploration schedules (``exploration_schedule``).
EXPLORATION_SCHEDULES = ("linear", "exponential")


@dataclass(frozen=True)
class QConfig(DeepConfig):
    """Fields DQN and its relatives share; names and meanings follow Stable-Baselines3's ``DQN``."""

    ALGO: ClassVar[str] = "q-learning"
    """The algorithm's name, which starts every validation message."""

    learning_rate: float = 1e-4
    """Adam step size."""
    buffer_size: int = 100_000
    """Replay capacity in transitions."""
    learning_starts: int = 1_000
    """Environment steps of uniform random actions before learning begins."""
    batch_size: int = 32
    """Transitions per gradient step."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 1.0
    """Target update coefficient: 1 copies (hard update), < 1 is Polyak averaging."""
    target_update_interval: int = 10_000
    """Environment steps between target updates; 0: no target network (the online net is its own target)."""
    train_freq: int = 4
    """Vector steps collected between training phases."""
    gradient_steps: int = 1
    """Gradient steps per training phase; -1 means as many as transitions collected."""
    exploration_schedule: str = "linear"
    """``linear`` (over ``exploration_fraction`` of training) or ``exponential`` (times ``epsilon_decay`` per episode)."""
    exploration_fraction: float = 0.1
    """Fraction of training over which epsilon falls to its final value (linear schedule)."""
    exploration_initial_eps: float = 1.0
    """Epsilon at the start."""
    exploration_final_eps: float = 0.05
    """Epsilon after the decay, the floor of the exponential one (also used by ``evaluate --stochastic``)."""
    epsilon_decay: float = 0.995
    """Factor epsilon is multiplied by after each finished episode (exponential schedule)."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer sizes of the MLP (image observations use the Nature CNN)."""
    activation: str = "relu"
    """Hidden activation (relu, tanh, elu, gelu, silu)."""
    max_grad_norm: float = 10.0
    """Clip the global gradient norm to this (<= 0: no clipping)."""
    double: bool = False
    """Double target: the online net picks the next action, the target net's distribution is used."""
    dueling: bool = False
    """Dueling head per atom: V(s) + A(s, a) - mean_a A(s, a)."""
    n_step: int = 1
    """Length of the multi-step return in the target."""
    prioritized: bool = False
    """Proportional prioritized replay (priority: the transition's |TD error|, or its loss)."""
    per_alpha: float = 0.6
    """Priority exponent alpha of prioritized replay."""
    per_beta0: float = 0.4
    """Initial importance-weight exponent beta, annealed linearly to 1 over training."""
    per_eps: float = 1e-6
    """Added to the loss so that no priority is zero."""
    optimizer_eps: float = 1e-8
    """Adam's epsilon."""
    torch_threads: int = 1
    """Torch intra-op threads (small networks run fastest on one or two)."""
    log_interval: int = 1_000
    """Environment steps between rows of training statistics."""

    def __post_init__(self):
        super().__post_init__()
        need = self.need
        need(self.learning_rate > 0, f"learning_rate must be > 0, got {self.learning_rate}")
        need(self.buffer_size >= self.batch_size >= 1, f"need buffer_size >= batch_size >= 1, got {self.buffer_size}, {self.batch_size}")
        need(self.learning_starts >= 0, f"learning_starts must be >= 0, got {self.learning_starts}")
        need(0.0 <= self.gamma <= 1.0, f"gamma must lie in [0, 1], got {self.gamma}")
        need(0.0 < self.tau <= 1.0, f"tau must lie in (0, 1], got {self.tau}")
        need(self.target_update_interval >= 0, f"target_update_interval must be >= 0 (0: no target network), got {self.target_update_interval}")
        need(self.train_freq >= 1, f"train_freq must be >= 1, got {self.train_freq}")
        need(self.gradient_steps >= 1 or self.gradient_steps == -1, f"gradient_steps must be >= 1 or -1, got {self.gradient_steps}")
        need(self.exploration_schedule in EXPLORATION_SCHEDULES,
             f"exploration_schedule must be one of {', '.join(EXPLORATION_SCHEDULES)}, got {self.exploration_schedule!r}")
        need(0.0 <= self.exploration_fraction <= 1.0, f"exploration_fraction must lie in [0, 1], got {self.exploration_fraction}")
        for name in ("exploration_initial_eps", "exploration_final_eps"):
            need(0.0 <= getattr(self, name) <= 1.0, f"{name} must lie in [0, 1], got {getattr(self, name)}")
        need(0.0 < self.epsilon_decay <= 1.0, f"epsilon_decay must lie in (0, 1], got {self.epsilon_decay}")
        need(len(self.hidden) >= 1 and all(h >= 1 for h in self.hidden), f"hidden sizes must be >= 1, got {self.hidden}")
        need(self.activation in ACTIVATIONS, f"activation must be one of {', '.join(ACTIVATIONS)}, got {self.activation!r}")
        need(self.n_step >= 1, f"n_step must be >= 1, got {self.n_step}")
        need(0.0 <= self.per_alpha <= 1.0, f"per_alpha must lie in [0, 1], got {self.per_alpha}")
        need(0.0 <= self.per_beta0 <= 1.0, f"per_beta0 must lie in [0, 1], got {self.per_beta0}")
        need(self.per_eps > 0, f"per_eps must be > 0, got {self.per_eps}")
        need(self.optimizer_eps > 0, f"optimizer_eps must be > 0, got {self.optimizer_eps}")
        need(self.torch_threads >= 1, f"torch_threads must be >= 1, got {self.torch_threads}")
        need(self.log_interval >= 1, f"log_interval must be >= 1, got {self.log_interval}")


def epsilon(config: QConfig, step: int, episodes: int) -> float:
    """Exploration rate after ``step`` environment steps and ``episodes`` finished episodes.

    Linear over the first ``exploration_fraction`` of training (SB3's schedule), or multiplied by
    ``epsilon_decay`` after every episode down to ``exploration_final_eps`` (the lecture's).
    """
    c = config
    if c.exploration_schedule == "exponential":
        return exponential_schedule(c.exploration_initial_eps, c.epsilon_decay, c.exploration_final_eps, episodes)
    return linear_schedule(c.exploration_initial_eps, c.exploration_final_eps, c.exploration_fraction,
                           step / c.total_timesteps)
