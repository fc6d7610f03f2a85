"""Bandits: the pure rules by hand, Sutton & Barto Fig. 2.2 and Fig. 2.4 on the testbed, the CLI."""

import json
import math

import numpy as np
import pytest

from bellmanrl.errors import ConfigError, UnknownAlgorithmError
from bellmanrl.tabular.bandits import (
    BanditTestbed,
    compare_bandits,
    gaussian_posterior,
    gradient_bandit_update,
    parse_agent,
    run_bandit,
    sample_average_update,
    softmax_probs,
    ucb_score,
)


def test_sample_average_by_hand():
    # rewards 1, 3, 2: running means 1, 2, 2
    q = sample_average_update(0.0, 1.0, 1)
    q = sample_average_update(q, 3.0, 2)
    assert q == pytest.approx(2.0)
    assert sample_average_update(q, 2.0, 3) == pytest.approx(2.0)


def test_ucb_score_by_hand():
    # Q = 0.5, N = 4, t = 100, c = 2: 0.5 + 2 sqrt(ln 100 / 4) = 0.5 + sqrt(4.60517) = 2.64596
    assert ucb_score(0.5, 4, 100, 2.0) == pytest.approx(0.5 + math.sqrt(math.log(100)), rel=1e-12)
    assert ucb_score(0.5, 0, 100, 2.0) == math.inf


def test_gradient_bandit_update_by_hand():
    h = np.zeros(2)
    probs = np.empty(2)
    softmax_probs(h, probs)
    assert probs == pytest.approx([0.5, 0.5])
    # r = 1, baseline 0.2, alpha 0.5: step 0.4; H(0) += 0.4 * 0.5, H(1) -= 0.4 * 0.5
    gradient_bandit_update(h, probs, 0, 1.0, 0.2, 0.5)
    assert h == pytest.approx([0.2, -0.2])
    softmax_probs(h, probs)
    assert probs[0] == pytest.approx(1.0 / (1.0 + math.exp(-0.4)))


def test_gaussian_posterior_by_hand():
    # prior N(0, 1), three unit-noise rewards summing to 6: mean 6/4, sd 1/2
    assert gaussian_posterior(6.0, 3) == pytest.approx((1.5, 0.5))


def test_parse_agent_and_errors():
    a = parse_agent("epsilon-greedy:epsilon=0.01")
    assert a.epsilon == 0.01 and a.alpha is None
    assert parse_agent("gradient:alpha=0.4:baseline=false").baseline is False
    assert parse_agent("optimistic").q_init == 5.0
    with pytest.raises(UnknownAlgorithmError, match="unknown bandit algorithm"):
        parse_agent("softmax")
    with pytest.raises(ConfigError, match="epsilon must lie"):
        parse_agent("epsilon-greedy:epsilon=2")
    with pytest.raises(ConfigError, match="arms"):
        BanditTestbed(arms=1)


def test_same_seed_same_curves():
    a = run_bandit("epsilon-greedy", runs=20, steps=50, seed=3)
    b = run_bandit("epsilon-greedy", runs=20, steps=50, seed=3)
    assert np.array_equal(a.average_reward, b.average_reward)


def test_fig_2_2_ordering_and_percent_optimal():
    """Sutton & Barto Fig. 2.2, 2000 runs x 1000 steps: epsilon 0.1 leads early, greedy trails throughout,
    and % optimal at the end is near the book's (about 80% for 0.1, 55% for 0.01, 35% for greedy)."""
    greedy, e01, e1 = compare_bandits(["greedy", "epsilon-greedy:epsilon=0.01", "epsilon-greedy:epsilon=0.1"],
                              runs=2000, steps=1000, seed=0)
    window = slice(900, 1000)
    opt = [100 * r.optimal_fraction[window].mean() for r in (greedy, e01, e1)]
    assert 30 < opt[0] < 40 and 50 < opt[1] < 65 and 75 < opt[2] < 84
    # epsilon 0.1 beats 0.01 early (steps 50..300), in reward and in % optimal
    early = slice(50, 300)
    assert e1.average_reward[early].mean() > e01.average_reward[early].mean() + 0.05
    assert e1.optimal_fraction[early].mean() > e01.optimal_fraction[early].mean() + 0.1
    # greedy is below both from step 100 on, in every 100-step block
    for lo in range(100, 1000, 100):
        blk = slice(lo, lo + 100)
        assert greedy.average_reward[blk].mean() < min(e01.average_reward[blk].mean(), e1.average_reward[blk].mean())
    # long-run rewards near the book's: greedy about 1.0, epsilon 0.1 about 1.35
    assert 0.95 < greedy.average_reward[window].mean() < 1.1
    assert 1.3 < e1.average_reward[window].mean() < 1.45


def test_fig_2_4_ucb_beats_epsilon_greedy():
    ucb, eps = compare_bandits(["ucb", "epsilon-greedy:epsilon=0.1"], runs=1000, steps=1000, seed=1)
    assert ucb.average_reward[200:].mean() > eps.average_reward[200:].mean() + 0.05
    # the spike of Fig. 2.4: step 11 (after every arm was tried once) is far above its neighbours
    assert ucb.average_reward[10] > ucb.average_reward[8] + 0.5


def test_thompson_and_gradient_learn():
    th = run_bandit("thompson", BanditTestbed(rewards="bernoulli"), runs=500, steps=500, seed=2)
    eps = run_bandit("epsilon-greedy", BanditTestbed(rewards="bernoulli"), runs=500, steps=500, seed=2)
    assert th.optimal_fraction[-100:].mean() > eps.optimal_fraction[-100:].mean()
    # Fig. 2.5: with the baseline the gradient bandit is insensitive to a +4 shift; without it, it suffers
    tb = BanditTestbed(mean=4.0)
    with_b = run_bandit("gradient:alpha=0.1", tb, runs=500, steps=1000, seed=4)
    without = run_bandit("gradient:alpha=0.1:baseline=false", tb, runs=500, steps=1000, seed=4)
    assert with_b.optimal_fraction[-100:].mean() > without.optimal_fraction[-100:].mean() + 0.2


def test_nonstationary_constant_step_beats_sample_average():
    tb = BanditTestbed(nonstationary=True)
    avg = run_bandit("epsilon-greedy", tb, runs=300, steps=3000, seed=5)
    const = run_bandit("epsilon-greedy:alpha=0.1", tb, runs=300, steps=3000, seed=5)
    assert const.optimal_fraction[-500:].mean() > avg.optimal_fraction[-500:].mean() + 0.05


def test_cli_bandit_json_and_error(tmp_path, capsys):
    from bellmanrl.cli.main import main

    assert main(["bandit", "greedy,ucb", "--runs", "50", "--steps", "100", "--json", "--plot",
                 str(tmp_path / "b.png")]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [r["algo"] for r in data["results"]] == ["greedy", "ucb"]
    assert len(data["results"][0]["optimal_fraction"]) == 100
    assert (tmp_path / "b.png").stat().st_size > 0
    assert main(["bandit", "epsilon-greedy:epsilon=2"]) == 2
    assert "epsilon must lie in [0, 1]" in capsys.readouterr().err
    assert main(["bandit", "nope"]) == 2
    assert "unknown bandit algorithm 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as done:
        main(["bandit", "--help"])
    assert done.value.code == 0 and "% optimal" in capsys.readouterr().out


def test_threads_do_not_change_the_curves():
    one = run_bandit("ucb", runs=250, steps=100, seed=7, threads=1)
    two = run_bandit("ucb", runs=250, steps=100, seed=7, threads=2)
    assert np.array_equal(one.average_reward, two.average_reward)
    assert np.array_equal(one.optimal_fraction, two.optimal_fraction)


def test_fig_2_3_optimistic_greedy_overtakes_realistic_epsilon_greedy():
    opt, real = compare_bandits(["optimistic", "epsilon-greedy:alpha=0.1"], runs=1000, steps=1000, seed=6)
    # early, optimism explores (worse); after a few hundred steps it picks the best arm more often
    assert opt.optimal_fraction[:5].mean() < real.optimal_fraction[:5].mean()
    assert opt.optimal_fraction[300:].mean() > real.optimal_fraction[300:].mean() + 0.05
    # the oscillation of Fig. 2.3: a peak of % optimal near step 11, then a dip
    assert opt.optimal_fraction[10] > opt.optimal_fraction[20] + 0.1
