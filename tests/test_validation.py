"""One validation style: every algorithm config checks itself with ``need`` and names itself in the error."""

import pytest

from bellmanrl.errors import ConfigError


@pytest.mark.parametrize("name", ["reinforce", "actor_critic", "a2c", "ppo", "dqn", "c51", "qrdqn", "rainbow"])
def test_deep_config_errors_name_the_algorithm_and_the_field(name):
    import importlib

    module = importlib.import_module(f"bellmanrl.deep.{name}")
    with pytest.raises(ConfigError, match=rf"^{module.NAME} config: total_timesteps must be >= 1, got 0$"):
        module.Config(total_timesteps=0)
    with pytest.raises(ConfigError, match=rf"^{module.NAME} config: gamma must lie in \[0, 1\], got 1.5$"):
        module.Config(gamma=1.5)


def test_policy_gradient_configs_share_their_fields_with_one_default_each():
    import dataclasses

    from bellmanrl.deep import a2c, actor_critic, ppo, reinforce
    from bellmanrl.deep.pg_config import PGConfig

    shared = {f.name for f in dataclasses.fields(PGConfig)}
    for module in (reinforce, actor_critic, a2c, ppo):
        assert shared <= {f.name for f in dataclasses.fields(module.Config)}
        assert issubclass(module.Config, PGConfig)
    assert ppo.Config().gamma == 0.98 and reinforce.Config().gamma == 0.99  # a restated default stays the algorithm's
    with pytest.raises(ConfigError, match="run on the CPU only"):
        ppo.Config(device="cuda")


def test_tabular_and_maintenance_configs_use_the_same_check():
    from bellmanrl.maintenance.iql import IQLConfig
    from bellmanrl.tabular import TabularConfig
    from bellmanrl.validation import Validated

    assert issubclass(TabularConfig, Validated) and issubclass(IQLConfig, Validated)
    with pytest.raises(ConfigError, match=r"^alpha must lie in \(0, 1\], got 2.0$"):
        TabularConfig(alpha=2.0)
    with pytest.raises(ConfigError, match=r"^exploration_fraction must lie in \(0, 1\], got 0.0$"):
        IQLConfig(exploration_fraction=0.0)


def test_iql_reads_its_former_field_name_with_a_warning():
    from bellmanrl.maintenance.iql import IQLConfig

    with pytest.warns(DeprecationWarning, match="'decay_fraction' is now called 'exploration_fraction'"):
        assert IQLConfig(decay_fraction=0.5) == IQLConfig(exploration_fraction=0.5)
    with pytest.raises(ConfigError, match="give only 'exploration_fraction'"):
        IQLConfig(decay_fraction=0.5, exploration_fraction=0.6)
