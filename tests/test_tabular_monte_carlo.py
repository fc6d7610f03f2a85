"""Monte Carlo with exploring starts (Fig. 5.2) and off-policy importance sampling (Fig. 5.4)."""

import gymnasium
import numpy as np
import pytest

from bellmanrl.envs import make_mdp
from bellmanrl.envs.blackjack import (
    BlackjackExploringStarts,
    blackjack_mdp,
    blackjack_state,
    blackjack_triple,
    dealer_outcomes,
)
from bellmanrl.envs.sutton_barto import one_state_mdp
from bellmanrl.errors import ConfigError
from bellmanrl.tabular import TabularConfig, learn
from bellmanrl.tabular.exact import greedy_policy, optimal_values
from bellmanrl.tabular.updates import ordinary_is_update, weighted_is_update


def fig_5_2_policy() -> np.ndarray:
    """Sutton & Barto Fig. 5.2, pi*: 0 stick, 1 hit, per decision state (as printed in the book)."""
    pi = np.ones(200, dtype=int)
    for s in range(200):
        p, d, u = blackjack_triple(s)
        if u:
            stick = p >= 19 or (p == 18 and 2 <= d <= 8)
        else:
            stick = p >= 17 or (13 <= p <= 16 and 2 <= d <= 6) or (p == 12 and 4 <= d <= 6)
        pi[s] = 0 if stick else 1
    return pi


@pytest.fixture(scope="module")
def blackjack():
    m = blackjack_mdp()
    return m, greedy_policy(m.q_from_v(optimal_values(m, 1.0)))


def test_dealer_and_deal_by_hand():
    # dealer showing 6 busts 42.32% of the time (infinite deck, stands on soft 17: standard tables)
    assert dealer_outcomes(6)[5] == pytest.approx(0.4232, abs=5e-5)
    # showing a ten: 21 only via ace hidden (1/13) or later draws; always a proper distribution
    for c in range(1, 11):
        assert dealer_outcomes(c).sum() == pytest.approx(1.0)
    assert dealer_outcomes(10)[4] >= 1 / 13
    m = blackjack_mdp()
    assert m.n_states == 203 and m.initial[:200].sum() == pytest.approx(1.0)
    # soft 21 first: a natural (ace + ten, 2 * 1/13 * 4/13) or an ace drawn onto a hard 10 by the forced
    # hits; hard 10 from two cards without an ace is 7 of the 81 ordered pairs 2..9 plus none with a ten
    soft21 = sum(m.initial[blackjack_state(21, d, 1)] for d in range(1, 11))
    assert soft21 > 8 / 169 + (7 / 169) * (1 / 13)
    # the dealer's card is independent of the player's hand: P(dealer shows a ten) = 4/13
    assert sum(m.initial[blackjack_state(p, 10, u)] for p in range(12, 22) for u in (0, 1)) == pytest.approx(4 / 13)
    assert blackjack_triple(blackjack_state(15, 7, 0)) == (15, 7, 0)
    with pytest.raises(ConfigError):
        blackjack_state(11, 3, 0)


def test_exact_optimum_is_fig_5_2(blackjack):
    _, pi = blackjack
    assert np.array_equal(pi[:200], fig_5_2_policy())


def test_fig_5_2_mc_exploring_starts_one_million_episodes(blackjack):
    m, pi = blackjack
    cfg = TabularConfig(episodes=1_000_000, alpha_schedule="1/n", seed=0)
    res = learn("mc-exploring-starts", m, cfg)
    assert res.path == "fast"
    agree = int((res.policy[:200] == pi[:200]).sum())
    assert agree >= 195, agree
    # and the greedy policy's exact value is within 0.002 of the optimum (-0.0466 per game)
    assert res.final_greedy_value == pytest.approx(res.optimal_start_value, abs=2e-3)


def test_mc_exploring_starts_generic_and_fast_on_a_grid():
    m = make_mdp("bellmanrl/SuttonGrid4x4-v0")
    opt_v = optimal_values(m, 1.0)
    for path in ("fast", "generic"):
        res = learn("mc-exploring-starts", "bellmanrl/SuttonGrid4x4-v0", TabularConfig(episodes=3000, alpha_schedule="1/n"),
                    path=path)
        assert res.path == path
        assert res.final_greedy_value == pytest.approx(res.optimal_start_value, abs=1e-9)
        assert np.abs(res.V - opt_v)[~m.terminal].mean() < 0.5


def test_gymnasium_blackjack_through_the_wrapper(blackjack):
    _, pi = blackjack
    env = BlackjackExploringStarts(gymnasium.make("Blackjack-v1"))
    obs, _ = env.reset(seed=0, options={"state": (20, 10, 0)})
    assert obs == (20, 10, 0) and sum(env.unwrapped.player) == 20
    res = learn("mc-exploring-starts", env, TabularConfig(episodes=15000, alpha_schedule="1/n"))
    assert res.path == "generic"
    q = res.q_table()
    agree = sum(int(np.argmax(q[blackjack_triple(s)]) == pi[s]) for s in range(200) if blackjack_triple(s) in q)
    assert agree >= 150, agree


def test_exploring_starts_need_a_resettable_env():
    env = gymnasium.make("Blackjack-v1")  # no start_states(): cannot choose the start
    with pytest.raises(ConfigError, match="reset to a chosen state"):
        learn("mc-exploring-starts", env, TabularConfig(episodes=5))


def test_importance_sampling_updates_by_hand():
    # ordinary: returns rho G = 2, 0, 4 -> running means 2, 1, 2
    v = ordinary_is_update(0.0, 1, 1.0, 2.0)
    v = ordinary_is_update(v, 2, 1.0, 0.0)
    assert ordinary_is_update(v, 3, 2.0, 2.0) == pytest.approx(2.0)
    # weighted: G = 1 with W = 2, then G = 4 with W = 1: (2 * 1 + 1 * 4) / 3 = 2
    v, c = weighted_is_update(0.0, 0.0, 1.0, 2.0)
    assert (v, c) == (pytest.approx(1.0), 2.0)
    v, c = weighted_is_update(v, c, 4.0, 1.0)
    assert (v, c) == (pytest.approx(2.0), 3.0)
    assert weighted_is_update(v, c, 100.0, 0.0) == (v, c)


def test_fig_5_4_ordinary_importance_sampling_has_infinite_variance():
    m = one_state_mdp()
    target = np.array([[1.0, 0.0], [0.5, 0.5]])  # always left; v_pi(s) = 1
    runs = {}
    for est in ("weighted", "ordinary"):
        cfg = TabularConfig(episodes=10000, importance_sampling=est)
        runs[est] = learn("off-policy-mc-prediction", m, cfg, seeds=100, policy=target, track_every=100)
        assert runs[est].V_target[0] == pytest.approx(1.0)
    w, o = runs["weighted"].value_rmse, runs["ordinary"].value_rmse  # (seeds, checkpoints), |V(s) - 1|
    # weighted IS: exactly 1 once one all-left episode was seen; by episode 100 in every run
    assert w[:, 0:].max() < 1e-12
    # ordinary IS: still far off after 10,000 episodes, and shrinking much slower than 1/sqrt(n)
    med_1k, med_10k = np.median(o[:, 9]), np.median(o[:, 99])
    assert med_10k > 0.1
    assert med_10k / med_1k > 0.5
    assert o[:, 99].max() > 1.0  # some run is more than 1 away (the figure's spikes)


def test_off_policy_mc_control_on_blackjack(blackjack):
    m, pi = blackjack
    for est in ("weighted", "ordinary"):
        res = learn("off-policy-mc", m, TabularConfig(episodes=500_000, epsilon=0.3, importance_sampling=est))
        assert res.final_greedy_value == pytest.approx(res.optimal_start_value, abs=3e-3)
        assert (res.policy[:200] == pi[:200]).sum() >= 185
    with pytest.raises(ConfigError, match="epsilon > 0"):
        learn("off-policy-mc", m, TabularConfig(episodes=10, epsilon=0.0))


def test_off_policy_prediction_generic_matches_weighted_answer_and_checks_coverage():
    m = one_state_mdp()
    target = np.array([[1.0, 0.0], [0.5, 0.5]])
    res = learn("off-policy-mc-prediction", "bellmanrl/OneState-v0", TabularConfig(episodes=300), policy=target,
                path="generic")
    assert res.V[0] == pytest.approx(1.0)
    never_left = np.array([[0.0, 1.0], [0.5, 0.5]])
    with pytest.raises(ConfigError, match="coverage"):
        learn("off-policy-mc-prediction", m, TabularConfig(episodes=10), policy=target, behaviour=never_left)
