"""One name per hyperparameter across the deep algorithms; old names read for one release."""

import dataclasses

import pytest

from bellmanrl.deep import a2c, actor_critic, dqn, ppo, reinforce
from bellmanrl.deep.registry import config_from_dict
from bellmanrl.errors import ConfigError
from bellmanrl.experiments.spaces import DEEP_DEFAULTS

MODULES = (a2c, actor_critic, dqn, ppo, reinforce)


@pytest.mark.parametrize("module, old, new, value", [
    (a2c, "nstep", "n_step", 3),
    (dqn, "adam_eps", "optimizer_eps", 1e-6),
    (ppo, "adam_eps", "optimizer_eps", 1e-6),
    (actor_critic, "critic_learning_rate", "value_learning_rate", 3e-3),
    (actor_critic, "log_every", "log_interval", 7),
    (reinforce, "normalize", "normalize_advantage", False),
])
def test_old_field_names_are_read_with_a_deprecation_warning(module, old, new, value):
    with pytest.warns(DeprecationWarning, match=f"'{old}'.*now called '{new}'"):
        cfg = config_from_dict(module.Config, {old: value})
    assert getattr(cfg, new) == value
    with pytest.raises(ConfigError, match="give only"):
        config_from_dict(module.Config, {old: value, new: value})


def test_one_name_per_concept_across_algorithms():
    names = {f.name for m in MODULES for f in dataclasses.fields(m.Config)}
    for old in ("adam_eps", "nstep", "critic_learning_rate", "normalize", "log_every"):
        assert old not in names, old
    for m in (a2c, dqn, ppo):
        assert "optimizer_eps" in {f.name for f in dataclasses.fields(m.Config)}


def test_deep_search_space_names_only_fields_some_config_has():
    names = {f.name for m in MODULES for f in dataclasses.fields(m.Config)}
    assert set(DEEP_DEFAULTS) <= names, set(DEEP_DEFAULTS) - names


def test_a2c_and_ppo_declare_and_validate_their_rollout_fields_once():
    from bellmanrl.deep.pg_config import PGConfig, RolloutConfig

    rollout = {f.name for f in dataclasses.fields(RolloutConfig)} - {f.name for f in dataclasses.fields(PGConfig)}
    assert rollout == {"n_steps", "gae_lambda", "lr_schedule", "vf_coef", "max_grad_norm", "normalize_advantage",
                       "optimizer_eps", "share_features_extractor"}
    for module in (a2c, ppo):
        assert issubclass(module.Config, RolloutConfig)
        with pytest.raises(ConfigError, match=rf"^{module.NAME} config: gae_lambda must lie in \[0, 1\], got 1.5$"):
            module.Config(gae_lambda=1.5)
        with pytest.raises(ConfigError, match=rf"^{module.NAME} config: lr_schedule must be 'constant' or 'linear'"):
            module.Config(lr_schedule="cosine")
    # a restated default stays the algorithm's: SB3's A2C rollouts of 5 steps, the zoo's PPO ones of 32
    assert (a2c.Config().n_steps, ppo.Config().n_steps) == (5, 32)
    assert (a2c.Config().normalize_advantage, ppo.Config().normalize_advantage) == (False, True)
