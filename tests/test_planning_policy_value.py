"""planning.policy_value: the one exact value of a policy from the start, by hand."""

import numpy as np
import pytest

from bellmanrl.errors import ConfigError, ImproperPolicyError
from bellmanrl.mdp import TabularMDP
from bellmanrl.planning import evaluate_exact, policy_value


def _three_state(gamma, loop_reward=1.0, initial=(1.0, 0.0, 0.0)):
    # state 0 -> terminal 2 (reward 1) with p 0.5, else stays (reward 0).
    # state 1 (never reached from 0): action 0 loops forever paying 1, action 1 ends paying 3.
    P = np.zeros((3, 2, 3))
    P[0, :] = [0.5, 0.0, 0.5]
    P[1, 0, 1] = 1.0
    P[1, 1, 2] = 1.0
    P[2, :, 2] = 1.0
    R = np.zeros((3, 2, 3))
    R[0, :, 2] = 1.0
    R[1, 0, 1] = loop_reward
    R[1, 1, 2] = 3.0
    return TabularMDP(P, R, gamma, terminal=[2], initial=list(initial))


def test_discounted_value_by_hand_and_equal_to_evaluate_exact():
    mdp = _three_state(0.9)
    # v0 = 0.5 * 1 + 0.5 * 0.9 * v0  ->  v0 = 0.5 / 0.55
    assert policy_value(mdp, np.array([0, 1, 0])) == pytest.approx(0.5 / 0.55, rel=1e-12)
    assert policy_value(mdp, np.array([0, 0, 0]), start=1) == pytest.approx(1.0 / 0.1, rel=1e-12)
    assert policy_value(mdp, np.array([0, 1, 0]), start=1) == pytest.approx(3.0)
    V = evaluate_exact(mdp, np.array([0, 0, 0]))
    assert policy_value(mdp, np.array([0, 0, 0])) == pytest.approx(V[0], rel=1e-12)


def test_gamma_one_unreached_rewarding_loop_does_not_matter():
    mdp = _three_state(1.0)
    # state 1 loops forever paying 1, but the start never reaches it: v(start) = 1 exactly
    assert policy_value(mdp, np.array([0, 0, 0])) == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(ImproperPolicyError):
        evaluate_exact(mdp, np.array([0, 0, 0]))  # the per-state values diverge at state 1


def test_gamma_one_reward_forever_gives_the_horizon_value_or_an_error():
    mdp = _three_state(1.0)
    assert policy_value(mdp, np.array([0, 0, 0]), horizon=7, start=1) == pytest.approx(7.0)
    with pytest.raises(ImproperPolicyError, match="no time limit"):
        policy_value(mdp, np.array([0, 0, 0]), start=1)
    with pytest.raises(ConfigError, match="start state"):
        policy_value(mdp, np.array([0, 0, 0]), start=5)


def test_stochastic_policy_and_zero_reward_loop():
    mdp = _three_state(1.0)
    pi = np.array([[1.0, 0.0], [0.5, 0.5], [1.0, 0.0]])
    # from state 1: v1 = 0.5 * (1 + v1) + 0.5 * 3  ->  v1 = 4
    assert policy_value(mdp, pi, start=1) == pytest.approx(4.0, rel=1e-12)
    # a loop that pays nothing is worth 0 under gamma = 1, time limit or not
    quiet = _three_state(1.0, loop_reward=0.0, initial=(0.0, 1.0, 0.0))
    assert policy_value(quiet, np.array([0, 0, 0])) == 0.0
