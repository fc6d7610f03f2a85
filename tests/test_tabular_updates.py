"""Tier 1: the pure update rules, schedules, exploration rules and config validation on hand numbers."""

import math

import numpy as np
import pytest

from bellmanrl.errors import ConfigError
from bellmanrl.tabular import TabularConfig
from bellmanrl.tabular import exploration as ex
from bellmanrl.tabular import schedules as sc
from bellmanrl.tabular.updates import (discounted_returns, double_q_update, expected_sarsa_update, first_visit_flags,
                                       mc_update, q_learning_update, sarsa_update, td0_update, td_target)


def test_sarsa_update_of_the_issue():
    # Q(s,a) = 0.8, reward 0, gamma 1, alpha 0.1, Q(s',a') = 0.9 -> 0.8 + 0.1 (0.9 - 0.8) = 0.81
    assert sarsa_update(0.8, 0.0, 1.0, 0.9, 0.1) == pytest.approx(0.81)


def test_terminal_step_does_not_bootstrap():
    # discount_t = 0 at termination: the target is the reward alone.
    assert sarsa_update(0.8, 1.0, 0.0, 123.0, 0.5) == pytest.approx(0.9)
    assert q_learning_update(0.8, 1.0, 0.0, [5.0, 7.0], 0.5) == pytest.approx(0.9)
    assert td0_update(0.2, 1.0, 0.0, 99.0, 1.0) == pytest.approx(1.0)


def test_td0_and_target_by_hand():
    assert td_target(1.0, 0.9, 2.0) == pytest.approx(2.8)
    # V = 0.5 + 0.2 (1 + 0.9 * 2 - 0.5) = 0.96
    assert td0_update(0.5, 1.0, 0.9, 2.0, 0.2) == pytest.approx(0.96)


def test_q_learning_uses_the_max():
    # target = 0 + 0.9 * max(0.2, 0.7, 0.4) = 0.63 ; 0.5 + 0.5 (0.63 - 0.5) = 0.565
    assert q_learning_update(0.5, 0.0, 0.9, [0.2, 0.7, 0.4], 0.5) == pytest.approx(0.565)
    assert q_learning_update(0.5, 0.0, 0.9, np.array([0.2, 0.7, 0.4]), 0.5) == pytest.approx(0.565)


def test_expected_sarsa_uses_the_expectation():
    # E = 0.25*1 + 0.75*3 = 2.5 ; target = 1 + 0.5*2.5 = 2.25 ; 2 + 0.1*(0.25) = 2.025
    assert expected_sarsa_update(2.0, 1.0, 0.5, [1.0, 3.0], [0.25, 0.75], 0.1) == pytest.approx(2.025)


def test_double_q_selects_with_one_table_and_evaluates_with_the_other():
    # table 1 picks argmax [1, 5, 2] = action 1; table 2 values it at 0.3: target 0.3 (gamma 1)
    assert double_q_update(0.0, 0.0, 1.0, [1.0, 5.0, 2.0], [9.0, 0.3, 9.0], 1.0) == pytest.approx(0.3)
    # ties in table 1 go to the lowest index
    assert double_q_update(0.0, 0.0, 1.0, [5.0, 5.0], [0.1, 0.9], 1.0) == pytest.approx(0.1)


def test_discounted_returns_and_bootstrap():
    assert discounted_returns([1.0, 0.0, 2.0], 0.5) == pytest.approx([1.5, 1.0, 2.0])
    # truncated episode: the tail is the estimate of the last state, 4 -> G_2 = 2 + 0.5*4 = 4
    assert discounted_returns([1.0, 0.0, 2.0], 0.5, bootstrap=4.0) == pytest.approx([2.0, 2.0, 4.0])
    assert discounted_returns([], 0.9) == []


def test_first_visit_flags_and_mc_update():
    assert first_visit_flags(["a", "b", "a", "c", "b"]) == [True, True, False, True, False]
    assert mc_update(1.0, 3.0, 0.25) == pytest.approx(1.5)
    # sample average: alpha = 1/n reproduces the mean of 2, 4, 9
    v = 0.0
    for n, g in enumerate([2.0, 4.0, 9.0], start=1):
        v = mc_update(v, g, 1.0 / n)
    assert v == pytest.approx(5.0)


def test_schedules_values_and_printing():
    lin = sc.LinearDecay(start=1.0, end=0.1, span=10)
    assert lin(0) == pytest.approx(1.0)
    assert lin(5) == pytest.approx(0.55)
    assert lin(50) == pytest.approx(0.1)
    exp = sc.ExponentialDecay(start=1.0, factor=0.5, floor=0.2)
    assert [exp(t) for t in range(4)] == pytest.approx([1.0, 0.5, 0.25, 0.2])
    assert sc.InverseCount()(0, 4) == pytest.approx(0.25)
    assert sc.PolynomialCount(start=1.0, power=0.5)(0, 4) == pytest.approx(0.5)
    assert "0.5" in str(exp) and "floor 0.2" in str(exp)
    assert sc.InverseCount().values(3) == pytest.approx([1.0, 0.5, 1 / 3])
    assert sc.from_params(exp.params()) == exp


def test_schedule_plot(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    ax = sc.ExponentialDecay(start=1.0, factor=0.99, floor=0.05).plot(200)
    assert len(ax.lines) == 1 and ax.lines[0].get_ydata()[-1] == pytest.approx(max(0.05, 0.99**199))


def test_greedy_tie_break_and_epsilon_greedy():
    q = [1.0, 3.0, 3.0, 0.0]
    assert ex.greedy_action(q, 0.1) == 1
    assert ex.greedy_action(q, 0.9) == 2
    assert ex.epsilon_greedy_action(q, 0.2, 0.5, 0.1) == 1  # u1 >= eps: greedy
    assert ex.epsilon_greedy_action(q, 0.2, 0.1, 0.99) == 3  # u1 < eps: uniform floor(0.99*4) = 3
    out = np.zeros(4)
    ex.epsilon_greedy_probs(q, 0.2, out)
    assert out == pytest.approx([0.05, 0.45, 0.45, 0.05])


def test_boltzmann_and_ucb():
    out = np.zeros(2)
    ex.boltzmann_probs([0.0, math.log(3.0)], 1.0, out)
    assert out == pytest.approx([0.25, 0.75])
    scratch = np.zeros(2)
    assert ex.boltzmann_action([0.0, math.log(3.0)], 1.0, 0.2, scratch) == 0
    assert ex.boltzmann_action([0.0, math.log(3.0)], 1.0, 0.3, scratch) == 1
    assert ex.ucb_action([5.0, 0.0], [3, 0], 1.0) == 1  # untried first
    # N(s) = 4: bonus sqrt(ln 4 / 1) = 1.177 for action 1, sqrt(ln 4 / 3) = 0.68 for action 0
    assert ex.ucb_action([1.0, 0.6], [3, 1], 1.0) == 1
    assert ex.ucb_action([1.0, 0.6], [3, 1], 0.0) == 0
    assert "epsilon-greedy" in str(TabularConfig(epsilon=0.3).exploration_strategy())


@pytest.mark.parametrize(
    "kwargs",
    [
        {"alpha": 0.0},
        {"alpha": 1.5},
        {"epsilon": -0.1},
        {"epsilon": 1.5},
        {"gamma": 1.2},
        {"episodes": 0},
        {"exploration": "greedy-ish"},
        {"alpha_schedule": "sometimes"},
        {"temperature": 0.0},
        {"epsilon_decay": 0.0},
        {"max_steps": 0},
        {"alpha": "fast"},
    ],
)
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(ConfigError):
        TabularConfig(**kwargs)


def test_config_from_dict():
    cfg = TabularConfig.from_dict({"alpha": 0.3, "epsilon": 0.05, "episodes": 200.0})
    assert cfg.episodes == 200 and isinstance(cfg.episodes, int)
    with pytest.raises(ConfigError, match="learning_rate"):
        TabularConfig.from_dict({"learning_rate": 0.3})
    assert cfg.replace(alpha=0.5).alpha == 0.5
    # epsilon_decay < 1 implies the exponential schedule
    assert TabularConfig(epsilon=1.0, epsilon_decay=0.9).epsilon_rate()(2) == pytest.approx(0.81)


def test_n_step_return_by_hand():
    from bellmanrl.tabular.updates import n_step_return

    # 1 + 0.5*0 + 0.25*2 + 0.125*4 = 2.0
    assert n_step_return([1.0, 0.0, 2.0], 0, 3, 0.5, 4.0) == pytest.approx(2.0)
    # a window inside the episode: r_1 + gamma r_2 + gamma^2 * boot = 0 + 0.5*2 + 0.25*4 = 2.0
    assert n_step_return([1.0, 0.0, 2.0], 1, 3, 0.5, 4.0) == pytest.approx(2.0)
    # terminated inside the window: no bootstrap
    assert n_step_return([1.0, 0.0, 2.0], 0, 3, 0.5, 0.0) == pytest.approx(1.5)


def test_kernel_generator_is_seeded_and_uniform():
    from bellmanrl.tabular.kernels import seed_states, uniforms

    a = uniforms(seed_states([3])[0], 200_000)
    b = uniforms(seed_states([3])[0], 200_000)
    c = uniforms(seed_states([4])[0], 200_000)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.min() >= 0.0 and a.max() < 1.0
    assert abs(a.mean() - 0.5) < 0.005 and abs(a.var() - 1 / 12) < 0.002
    # deciles each hold about 10% (a chi-square test at 10 bins, generous bound)
    counts = np.histogram(a, bins=10, range=(0, 1))[0]
    assert ((counts - 20_000) ** 2 / 20_000).sum() < 40


def test_step_kernels_compile_without_reference_counting():
    # Every array argument and row view of a step was an atomic count update under Numba's
    # reference counting (most of a step's time); the step functions are compiled without it.
    # The allocating helpers they call keep it, explicitly (Numba would inherit the caller's flag).
    from bellmanrl.tabular import kernels

    for name in ("next_uniform", "sample_next", "choose", "rate", "q_learning_episode", "sarsa_episode",
                 "expected_sarsa_episode", "double_q_episode", "mc_control_episode", "n_step_sarsa_episode",
                 "sarsa_lambda_episode", "dyna_episode", "prioritized_sweeping_episode", "n_step_td_episode"):
        assert getattr(kernels, name).targetoptions.get("_nrt") is False, name
    for name in ("first_visit_q_backup", "prediction_episode", "td_lambda_offline_episode", "uniforms"):
        assert getattr(kernels, name).targetoptions.get("_nrt") is True, name
