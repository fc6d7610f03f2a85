"""What each algorithm needs of an environment, and what each registered environment offers."""

import json

import gymnasium
import numpy as np
import pytest

from bellmanrl.envs import make
from bellmanrl.errors import ConfigError
from bellmanrl.tabular import ALGORITHM_SPECS


def test_algorithm_needs():
    assert ALGORITHM_SPECS["mc-exploring-starts"].needs == ("episodic", "start-state")
    assert ALGORITHM_SPECS["q-learning"].needs == ()
    assert "episodic" in ALGORITHM_SPECS["off-policy-mc"].needs and "episodic" in ALGORITHM_SPECS["td-lambda"].needs
    assert all(spec.fast for spec in ALGORITHM_SPECS.values())  # every algorithm has its compiled twin


def test_tabular_env_resets_to_a_state():
    env = make("bellmanrl/DynaMaze-v0")
    obs, _ = env.reset(seed=0, options={"state": 5})
    assert obs == 5 and 5 in env.unwrapped.start_states()
    assert all(not env.unwrapped.mdp.terminal[s] for s in env.unwrapped.start_states())
    with pytest.raises(ConfigError, match="state index"):
        env.reset(options={"state": 999})


def test_cli_envs_lists_offers_and_needs(capsys):
    from bellmanrl.cli.main import main

    assert main(["envs", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    offers = {e["id"]: e["offers"] for e in data["envs"]}
    assert offers["bellmanrl/Blackjack-v0"] == ["episodic", "start-state", "model"]
    assert "deterministic" in offers["bellmanrl/DynaMaze-v0"]
    assert "deterministic" not in offers["bellmanrl/FrozenLake-v0"]
    needs = {a["name"]: a["needs"] for a in data["algorithms"]}
    assert needs["mc-exploring-starts"] == ["episodic", "start-state"]
    assert main(["envs"]) == 0
    text = capsys.readouterr().out
    assert "what they need of an environment" in text and "prioritized-sweeping" in text


def test_gymnasium_blackjack_is_listed_by_gymnasium_not_us():
    # our exact model and Gymnasium's game are different ids; the wrapper bridges the two
    assert "Blackjack-v1" in gymnasium.envs.registration.registry


NEW_ALGOS = ["mc-exploring-starts", "off-policy-mc", "off-policy-mc-prediction", "n-step-td", "td-lambda",
             "td-lambda-online", "dyna-q", "dyna-q-plus", "prioritized-sweeping"]


@pytest.mark.parametrize("algo", NEW_ALGOS)
def test_one_seed_one_result_whatever_the_threads(algo):
    from bellmanrl.tabular import TabularConfig, learn

    cfg = TabularConfig(episodes=30, seed=3, max_steps=200, planning_steps=3)
    paths = ("fast", "generic") if ALGORITHM_SPECS[algo].fast else ("generic",)
    for path in paths:
        a = learn(algo, "bellmanrl/DynaMaze-v0", cfg, seeds=3, path=path, threads=1, exact=False)
        b = learn(algo, "bellmanrl/DynaMaze-v0", cfg, seeds=3, path=path, threads=2, exact=False)
        assert np.array_equal(a.V_per_seed, b.V_per_seed) and np.array_equal(a.lengths, b.lengths)
        assert not np.array_equal(a.lengths[0], a.lengths[1])  # seeds differ from each other
