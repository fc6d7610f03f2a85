"""The registry: every registered environment passes Gymnasium's check_env; named errors for bad ids and kwargs."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from bellmanrl.envs import (
    ENV_SPECS,
    PARALLEL_ENVS,
    list_envs,
    make,
    make_chain,
    make_mdp,
    make_parallel,
    register_parallel,
)
from bellmanrl.envs.registry import gymnasium_ids
from bellmanrl.errors import ConfigError, UnknownEnvironmentError

ALL_IDS = gymnasium_ids()


def test_registry_holds_the_issue_environments():
    for env_id in [
        "bellmanrl/FrozenLake-v0",
        "bellmanrl/GridWorld-v0",
        "bellmanrl/RussellNorvig4x3-v0",
        "bellmanrl/SuttonGrid4x4-v0",
        "bellmanrl/RobotGrid3x3-v0",
    ]:
        assert env_id in ALL_IDS


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_check_env(env_id):
    """As Gymnasium's tests/envs/test_envs.py: the unwrapped env passes check_env without warnings."""
    spec = gymnasium.spec(env_id)
    modes = spec.make(disable_env_checker=True).unwrapped.metadata.get("render_modes", [])
    kwargs = {"render_mode": "rgb_array"} if "rgb_array" in modes else {}
    env = spec.make(disable_env_checker=True, **kwargs).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=not kwargs)
    messages = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    assert messages == []
    env.close()


@pytest.mark.parametrize("env_id", sorted(k for k, s in ENV_SPECS.items() if s.mdp_factory is not None))
def test_env_model_is_make_mdp_model(env_id):
    env = make(env_id)
    a, b = env.unwrapped.mdp, make_mdp(env_id)
    assert np.array_equal(a.P_dense(), b.P_dense())
    assert np.array_equal(a.R_dense(), b.R_dense())
    assert np.array_equal(a.terminal, b.terminal) and np.array_equal(a.initial, b.initial)


@pytest.mark.parametrize("maker, env_id, match", [
    (make, "bellmanrl/FrozenLak-v0", "FrozenLake-v0"),
    (make_mdp, "bellmanrl/SutonGrid4x4-v0", "did you mean"),
    (make_chain, "wether", "Weather"),
    (make_parallel, "bellmanrl/NoSuchThing-v0", "NoSuchThing"),
], ids=["make", "make_mdp", "make_chain", "make_parallel"])
def test_unknown_id_names_close_matches(maker, env_id, match):
    with pytest.raises(UnknownEnvironmentError, match=match):
        maker(env_id)


def test_parallel_registry_round_trip():
    register_parallel("bellmanrl/TestParallel-v0", lambda n=2: {"agents": n}, "a dummy parallel env")
    try:
        assert make_parallel("bellmanrl/TestParallel-v0", n=3) == {"agents": 3}
        assert ("bellmanrl/TestParallel-v0", "a dummy parallel env") in list_envs()
        with pytest.raises(ConfigError, match="make_parallel"):
            make("bellmanrl/TestParallel-v0")
        with pytest.raises(ConfigError, match="takes no argument 'm'"):
            make_parallel("bellmanrl/TestParallel-v0", m=1)
    finally:
        PARALLEL_ENVS.pop("bellmanrl/TestParallel-v0")


def test_unknown_keyword_is_a_config_error():
    with pytest.raises(ConfigError, match="is_slipery.*did you mean 'is_slippery'"):
        make("bellmanrl/FrozenLake-v0", is_slipery=False)
    with pytest.raises(ConfigError, match="map_nme"):
        make_mdp("bellmanrl/FrozenLake-v0", map_nme="8x8")


def test_time_limits_follow_the_map():
    assert make("bellmanrl/FrozenLake-v0").spec.max_episode_steps == 100
    assert make("bellmanrl/FrozenLake-v0", map_name="8x8").spec.max_episode_steps == 200
    assert make("bellmanrl/FrozenLake8x8-v0").spec.max_episode_steps == 200
    assert make("bellmanrl/FrozenLake-v0", map_name="8x8", max_episode_steps=7).spec.max_episode_steps == 7


def test_list_envs_has_envs_and_chains_with_descriptions():
    rows = dict(list_envs())
    assert "Weather" in rows and "WeatherWindy" in rows
    assert "bellmanrl/FrozenLake-v0" in rows
    assert all(isinstance(d, str) and d and "\n" not in d for d in rows.values())


def test_make_mdp_takes_gamma_everywhere():
    for env_id in ["bellmanrl/FrozenLake-v0", "bellmanrl/RussellNorvig4x3-v0", "bellmanrl/SuttonGrid4x4-v0",
                   "bellmanrl/RobotGrid3x3-v0", "bellmanrl/GridWorld-v0"]:
        assert make_mdp(env_id, gamma=0.5).gamma == 0.5


def test_make_mdp_reads_gymnasium_toy_text_tables():
    mdp = make_mdp("FrozenLake-v1", gamma=0.9)
    assert mdp.n_states == 16 and mdp.gamma == 0.9
    ours = make_mdp("bellmanrl/FrozenLake-v0")
    assert np.array_equal(mdp.P_dense(), ours.P_dense()) and np.array_equal(mdp.initial, ours.initial)
