"""Validation of the fields every policy-gradient Config shares (REINFORCE, actor-critic, A2C, PPO)."""

from __future__ import annotations

from bellmanrl.errors import ConfigError


def check_common(cfg) -> None:
    """Validate the fields every policy-gradient Config shares; raise ConfigError naming the field."""
    if cfg.total_timesteps < 1:
        raise ConfigError(f"total_timesteps must be >= 1, got {cfg.total_timesteps}")
    if cfg.n_envs < 1:
        raise ConfigError(f"n_envs must be >= 1, got {cfg.n_envs}")
    if not 0.0 <= cfg.gamma <= 1.0:
        raise ConfigError(f"gamma must lie in [0, 1], got {cfg.gamma}")
    if cfg.learning_rate <= 0:
        raise ConfigError(f"learning_rate must be positive, got {cfg.learning_rate}")
    if not cfg.hidden or any(int(h) < 1 for h in cfg.hidden):
        raise ConfigError(f"hidden must be a non-empty list of positive sizes, got {cfg.hidden}")
    if cfg.device not in ("cpu", "cuda"):
        raise ConfigError(f"device must be 'cpu' or 'cuda', got {cfg.device!r}")
    if cfg.device == "cuda":
        raise ConfigError("the policy-gradient algorithms run on the CPU only (their small MLPs and "
                          "per-step acting are faster there); use --device cpu")
    if cfg.torch_threads is not None and cfg.torch_threads < 1:
        raise ConfigError(f"torch_threads must be >= 1, got {cfg.torch_threads}")
