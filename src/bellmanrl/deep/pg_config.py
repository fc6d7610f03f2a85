"""Validation of the fields every policy-gradient Config shares (REINFORCE, actor-critic, A2C, PPO),
and of the configs of seeds trained together."""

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
