"""Markov chains and reward processes against hand-computed numbers."""

import numpy as np
import pytest

from bellmanrl.envs import make_chain
from bellmanrl.errors import ConvergenceError, ModelError, ProbabilityError, ShapeError, StochasticError
from bellmanrl.mdp.chain import MarkovChain, MarkovRewardProcess


def test_weather_preset():
    w = make_chain("Weather")
    assert w.state_labels == ("sunny", "rainy", "cloudy")
    np.testing.assert_array_equal(w.P, [[0.2, 0.6, 0.2], [0.3, 0, 0.7], [0.5, 0, 0.5]])


def test_weather_two_step_distribution_by_hand():
    w = make_chain("Weather")
    # pi_1 = row "sunny" = (0.2, 0.6, 0.2); pi_2 = 0.2*(.2,.6,.2) + 0.6*(.3,0,.7) + 0.2*(.5,0,.5)
    np.testing.assert_allclose(w.distribution("sunny", 1), [0.2, 0.6, 0.2])
    np.testing.assert_allclose(w.distribution("sunny", 2), [0.32, 0.12, 0.56])
    seq = w.distributions([0.5, 0.5, 0.0], 2)
    np.testing.assert_allclose(seq[1], [0.25, 0.3, 0.45])
    np.testing.assert_allclose(seq[2], seq[1] @ w.P)


def test_weather_stationary_by_hand():
    """pi_r = 0.6 pi_s, pi_c = 0.4 pi_s + 1.4 pi_r = 1.24 pi_s, so pi = (25, 15, 31) / 71."""
    st = make_chain("Weather").stationary()
    assert st.unique and st.periods == [1]
    np.testing.assert_allclose(st.distribution, np.array([25, 15, 31]) / 71, atol=1e-12)


def test_weather_windy_preset_and_stationary():
    ww = make_chain("WeatherWindy")
    assert ww.state_labels == ("cloudy", "rainy", "windy")
    P = ww.P
    assert P[0, 1] == 0.7 and P[0, 2] == 0.3 and P[1, 1] == 0.8 and P[1, 0] == 0.2 and P[2, 1] == 1.0
    # pi_c = 0.2 pi_r, pi_w = 0.3 pi_c = 0.06 pi_r, so pi = (10, 50, 3) / 63
    np.testing.assert_allclose(ww.stationary_distribution(), np.array([10, 50, 3]) / 63, atol=1e-12)
    np.testing.assert_allclose(ww.distribution("cloudy", 400), np.array([10, 50, 3]) / 63, atol=1e-10)


def test_reducible_chain_is_reported():
    c = MarkovChain([[1, 0, 0], [0.3, 0.4, 0.3], [0, 0, 1]], ["left", "mid", "right"])
    st = c.stationary()
    assert not st.unique and st.distribution is None
    assert st.closed_classes == [[0], [2]]
    np.testing.assert_array_equal(st.per_class[0], [1, 0, 0])
    np.testing.assert_array_equal(st.per_class[1], [0, 0, 1])
    assert not c.is_irreducible()
    with pytest.raises(ModelError, match=r"not unique: 2 closed classes \{left\} \{right\}"):
        c.stationary_distribution()


def test_transient_states_get_zero_and_periodic_chain_is_flagged():
    c = MarkovChain([[0.5, 0.5, 0], [0, 0, 1], [0, 1, 0]])
    st = c.stationary()
    assert st.unique and st.closed_classes == [[1, 2]] and st.periods == [2]
    np.testing.assert_allclose(st.distribution, [0, 0.5, 0.5])


def test_sampling_is_seeded_and_follows_P():
    w = make_chain("Weather")
    a = w.sample(20000, np.random.default_rng(3), start="sunny")
    b = w.sample(20000, np.random.default_rng(3), start="sunny")
    assert a[0] == 0 and np.array_equal(a, b)
    assert not np.array_equal(a, w.sample(20000, np.random.default_rng(4), start="sunny"))
    freq = np.bincount(a, minlength=3) / a.size
    np.testing.assert_allclose(freq, np.array([25, 15, 31]) / 71, atol=0.02)
    assert not np.any((a[:-1] == 1) & (a[1:] == 1))  # P(rainy | rainy) = 0
    with pytest.raises(ModelError, match="Generator"):
        w.sample(3, 0)


def test_chain_validation_names_the_row():
    with pytest.raises(StochasticError, match=r"row 1 \(b\).*0.9"):
        MarkovChain([[1, 0], [0.5, 0.4]], ["a", "b"])
    with pytest.raises(ProbabilityError, match=r"P\[0, 1\]"):
        MarkovChain([[1.2, -0.2], [0, 1]])
    with pytest.raises(ShapeError):
        MarkovChain([[1, 0, 0], [0, 1, 0]])


def test_mrp_values_by_hand_solve_and_iteration_agree():
    """Two states: v_a = 1 + 0.5 (0.5 v_a + 0.5 v_b), v_b = 2 + 0.5 v_b -> v_b = 4, v_a = 8/3 ... by hand."""
    mrp = MarkovRewardProcess([[0.5, 0.5], [0, 1]], [1.0, 2.0], 0.5)
    # v_b = 2 / (1 - 0.5) = 4; v_a (1 - 0.25) = 1 + 0.25 * 4 -> v_a = 2 / 0.75 = 8/3
    np.testing.assert_allclose(mrp.value(), [8 / 3, 4.0], atol=1e-12)
    it = mrp.value_iteration(theta=1e-12)
    assert it.converged and it.iterations > 10
    np.testing.assert_allclose(it.values, mrp.value(), atol=1e-10)


def test_mrp_episodic_gamma_one_and_singular():
    # a -> b -> end; reward 1 on leaving each state; gamma = 1 with a terminal state
    mrp = MarkovRewardProcess([[0, 1, 0], [0, 0, 1], [0, 0, 1]], [1, 1, 0], 1.0, terminal=[2])
    np.testing.assert_allclose(mrp.value(), [2, 1, 0])
    np.testing.assert_allclose(mrp.value_iteration().values, [2, 1, 0])
    loop = make_chain("Weather").with_rewards([1, 0, 0], 1.0)
    with pytest.raises(ModelError, match="singular"):
        loop.value()
    with pytest.raises(ConvergenceError):
        loop.value_iteration(max_iterations=50)


def test_mrp_transition_rewards_reduce_to_expected():
    mrp = MarkovRewardProcess([[0.5, 0.5], [1, 0]], [[2, 4], [1, 1]], 0.0)
    np.testing.assert_allclose(mrp.r, [3, 1])
    np.testing.assert_allclose(mrp.value(), [3, 1])
