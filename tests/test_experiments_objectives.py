"""The exact score of a policy, checked on hand-solvable models and FrozenLake's known optimum."""

import numpy as np
import pytest

from bellmanrl.errors import ConfigError, UnknownAlgorithmError, UnknownEnvironmentError
from bellmanrl.experiments.objectives import ObjectiveSpec, algorithm_family, check_env, env_model, policy_value, run_trial
from bellmanrl.mdp import TabularMDP


def _two_state(gamma, stay_reward=0.0):
    # state 0: action 0 reaches terminal state 1 with p = 0.5 (reward 1), else stays (reward stay_reward)
    P = np.zeros((2, 1, 2))
    P[0, 0] = [0.5, 0.5]
    P[1, 0, 1] = 1.0
    R = np.zeros((2, 1, 2))
    R[0, 0, 1] = 1.0
    R[0, 0, 0] = stay_reward
    return TabularMDP(P, R, gamma, terminal=[1], initial=[1.0, 0.0])


def test_policy_value_discounted_by_hand():
    # v0 = 0.5 * 1 + 0.5 * 0.9 * v0  ->  v0 = 0.5 / 0.55
    assert policy_value(_two_state(0.9), np.array([0, 0])) == pytest.approx(0.5 / 0.55, rel=1e-12)


def test_policy_value_undiscounted_proper():
    # gamma = 1: the episode ends with probability 1 and pays 1
    assert policy_value(_two_state(1.0), np.array([0, 0])) == pytest.approx(1.0, rel=1e-12)


def _loop(reward):
    # state 0: action 0 stays forever (reward `reward`), action 1 ends the episode (reward 2)
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0
    P[0, 1, 1] = 1.0
    P[1, :, 1] = 1.0
    R = np.zeros((2, 2, 2))
    R[0, 0, 0] = reward
    R[0, 1, 1] = 2.0
    return TabularMDP(P, R, 1.0, terminal=[1], initial=[1.0, 0.0])


def test_policy_value_improper_policies_under_gamma_one():
    # looping forever with no reward is worth exactly 0, time limit or not
    assert policy_value(_loop(0.0), np.array([0, 0])) == 0.0
    # looping with reward 0.5 diverges: the value of the time-limited episode, 7 * 0.5
    assert policy_value(_loop(0.5), np.array([0, 0]), horizon=7) == pytest.approx(3.5)
    with pytest.raises(ConfigError, match="no time limit"):
        policy_value(_loop(0.5), np.array([0, 0]))
    assert policy_value(_loop(0.5), np.array([1, 1])) == pytest.approx(2.0)


def test_frozenlake_optimum_is_14_over_17():
    # Slippery 4x4 FrozenLake, gamma = 1: the optimal success probability from the start is
    # 14/17 = 0.8235..., reached by this policy (0 = left, 1 = down, 2 = right, 3 = up).
    model = env_model("FrozenLake-v1")
    assert model.horizon == 100 and model.mdp.initial[0] == 1.0
    pi = np.array([0, 3, 3, 3, 0, 0, 0, 0, 3, 1, 0, 0, 0, 2, 1, 0])
    assert policy_value(model.mdp, pi, model.horizon) == pytest.approx(14 / 17, abs=1e-12)
    # always "left" never leaves the left column's safe cells and never reaches the goal
    assert policy_value(model.mdp, np.zeros(16, dtype=int), model.horizon) == 0.0


def test_names_are_checked_up_front():
    with pytest.raises(UnknownAlgorithmError, match="module:function"):
        algorithm_family("not-an-algorithm")
    with pytest.raises(UnknownEnvironmentError, match="FrozenLake"):
        check_env("FrozenLak-v1")
    with pytest.raises(ConfigError, match="seeds"):
        ObjectiveSpec("q-learning", "FrozenLake-v1", seeds=0)


def test_run_trial_reports_running_means_per_seed():
    reports = []
    spec = ObjectiveSpec(lambda params, seed, spec: 10.0 * seed + params["b"], "FrozenLake-v1", seeds=3, base_seed=1)
    out = run_trial(spec, {"b": 1.0}, report=lambda k, v: reports.append((k, v)))
    assert out.seed_values == [11.0, 21.0, 31.0] and out.value == pytest.approx(21.0)
    assert reports == [(1, 11.0), (2, 16.0)]  # the last seed's mean is the trial's value


def test_deep_algorithm_is_scored_by_its_final_returns():
    from bellmanrl.experiments.objectives import run_seed

    spec = ObjectiveSpec("reinforce", "CartPole-v1", seeds=1, fixed={"total_timesteps": 600})
    out = run_seed(spec, {"learning_rate": 1e-3}, seed=0)
    assert out.measure == "return" and out.env_steps >= 600 and out.curve.size >= 10
    last = max(1, out.curve.size // 10)  # the final return: the last 10% of episodes, as every family counts it
    assert out.value == pytest.approx(out.curve[-last:].mean())
    again = run_seed(spec, {"learning_rate": 1e-3}, seed=0)
    assert np.array_equal(again.curve, out.curve)  # one seed, one result
    with pytest.raises(ConfigError, match="total_timesteps"):
        run_seed(ObjectiveSpec("reinforce", "CartPole-v1", seeds=1, episodes=10), {}, seed=0)
