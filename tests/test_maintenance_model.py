"""The exact model of Maintenance-v0: hand-checked transitions, agreement with the simulator,
the optimum against every heuristic, and Q-learning against the optimum."""

import math

import numpy as np
import pytest

from bellmanrl.maintenance.config import load_config
from bellmanrl.maintenance.env import MaintenanceEnv
from bellmanrl.maintenance.model import build_model
from bellmanrl.maintenance.policies import (
    default_thresholds,
    exact_start_value,
    local_choice,
    optimal_policy,
    preventive_controller,
    random_controller,
    random_policy_matrix,
    tabulate,
)
from bellmanrl.maintenance.simulation import simulate
from bellmanrl.maintenance.thresholds import search_thresholds
from bellmanrl.maintenance.weibull import expected_one_minus_eta
from bellmanrl.planning import evaluate_exact

CFG = load_config()


@pytest.fixture(scope="module")
def model():
    return build_model(CFG)


def test_model_transitions_by_hand(model):
    mdp = model.mdp
    P = mdp.P_csr
    s0 = 0
    assert model.states[s0] == (0, 0, 0, 0, 0, 0, 0, 0)
    row = P[s0 * 3 + 0].toarray().ravel()
    both = model.state_of((0, 0, 0, 0, 1, 1, 0, 0))
    c1_fails = model.state_of((2, 0, 1, 0, 1, 1, 0, 0))
    # S1(1) S2(1) = exp(-1/16 - 1/64)
    assert row[both] == pytest.approx(math.exp(-1 / 16 - 1 / 64), abs=1e-14)
    assert row[c1_fails] == pytest.approx((1 - math.exp(-1 / 16)) * math.exp(-1 / 64), abs=1e-14)
    assert mdp.r_sa[s0, 0] == pytest.approx(math.exp(-1 / 16 - 1 / 64))  # reward 1 only if nothing fails
    # a planned maintenance of c2 at age 3 pays E[1 - eta | f > 3] and moves to 2 steps left
    s = model.state_of((0, 0, 0, 0, 3, 3, 0, 0))
    nxt = P[s * 3 + 2].toarray().ravel()
    assert nxt[model.state_of((1, 1, 0, 0, 3, 3, 2, 2))] == 1.0
    assert mdp.r_sa[s, 2] == pytest.approx(expected_one_minus_eta(3, 2.0, 8.0))
    # invalid (working component of a broken machine): -2, nothing changes
    b = model.state_of((2, 0, 1, 0, 4, 4, 0, 0))
    assert mdp.r_sa[b, 2] == -2.0 and P[b * 3 + 2, b] == 1.0
    assert model.caps == (15, 30)


def _finite_horizon_values(model, policy, H, gamma):
    """Exact E[sum_{t<H} gamma^t r_t] and E[sum_{t<H} r_t] from s0 for a deterministic policy."""
    mdp = model.mdp
    S, A = mdp.n_states, mdp.n_actions
    P = mdp.P_csr[np.arange(S) * A + policy]
    r = mdp.r_sa[np.arange(S), policy]
    d = np.zeros(S)
    d[0] = 1.0
    disc = undisc = 0.0
    for t in range(H):
        disc += gamma**t * (d @ r)
        undisc += d @ r
        d = P.T @ d
    return disc, undisc


@pytest.mark.parametrize("thresholds", [(2.0, 4.0), (4.0, 9.0)])
def test_simulator_and_model_agree(thresholds):
    """Returns of a fixed policy in the Weibull simulator lie within 4 standard errors of the model's."""
    cfg = load_config(horizon=60)
    model = build_model(cfg)
    n = 1500
    st = simulate(cfg, preventive_controller(cfg, thresholds), n, seed=2024)
    disc, undisc = _finite_horizon_values(model, tabulate(model, thresholds), cfg.horizon, cfg.gamma)
    for sim, exact in ((st.discounted, disc), (st.reward, undisc)):
        se = sim.std(ddof=1) / math.sqrt(n)
        assert abs(sim.mean() - exact) < 4 * se, (sim.mean(), exact, se)
    # and the simulator does pay the realized 1 - eta, not its expectation: values vary
    assert len(set(np.round(st.one_minus_eta, 6))) > 5


def test_model_dynamics_env_samples_the_model(model):
    env = MaintenanceEnv(dynamics="model")
    assert env.unwrapped.mdp is model.mdp
    obs, info = env.reset(seed=3)
    assert obs == 0 and info["action_mask"].tolist() == [1, 1, 1]
    total = 0.0
    for _ in range(50):
        obs, r, *_ = env.step(0)
        total += r
    assert 0 <= total <= 50


def test_tabulated_heuristics_equal_the_controllers(model):
    for th in (None, (2.0, 4.0), (3.0, 3.0), (1.0, 1e9)):
        tab = tabulate(model, th)
        direct = np.array([local_choice(k, CFG, th) for k in model.states])
        assert np.array_equal(tab, direct)


def test_exact_optimum_beats_every_heuristic(model):
    policy, res = optimal_policy(CFG)
    assert res.converged
    v_opt = float(evaluate_exact(model.mdp, policy)[0])
    assert exact_start_value(model, policy) == pytest.approx(v_opt, rel=1e-10)
    corrective = exact_start_value(model, tabulate(model, None))
    preventive = exact_start_value(model, tabulate(model, default_thresholds(CFG)))
    random = float(evaluate_exact(model.mdp, random_policy_matrix(model))[0])
    best = search_thresholds(CFG)
    assert best.thresholds == (2.0, 3.0)
    for v in (corrective, preventive, random):
        assert v < v_opt - 0.05
    assert best.value <= v_opt + 1e-9  # the best thresholds tie with the optimum here
    assert v_opt == pytest.approx(11.2557, abs=1e-4)
    assert corrective == pytest.approx(6.0285, abs=1e-4)
    # V* is a fixed point of the optimality backup
    assert np.max(np.abs(model.mdp.bellman_optimality(res.V) - res.V)) < 1e-6


def test_q_learning_reaches_88_percent_of_the_optimum(model):
    """2000 episodes on the fast path, seed 0: measured 91.1 % of v*(s0) (seeds 0-3: 91-95 %)."""
    from bellmanrl.tabular import TabularConfig, learn

    E = 2000
    cfg = TabularConfig(episodes=E, alpha=0.1, epsilon=1.0, epsilon_decay=0.05 ** (1 / 1600), epsilon_min=0.05,
                        gamma=CFG.gamma, max_steps=CFG.horizon, seed=0)
    res = learn("q-learning", model.mdp, cfg, seeds=1)
    greedy = np.argmax(res.Q_per_seed[0], axis=1)
    v = exact_start_value(model, greedy)
    v_opt = exact_start_value(model, optimal_policy(CFG)[0])
    assert v >= 0.88 * v_opt, v / v_opt
    # and it beats the random and corrective policies by far
    assert v > 1.5 * exact_start_value(model, tabulate(model, None))


def test_random_controller_uses_only_valid_actions():
    cfg = CFG.with_overrides(horizon=100)
    st = simulate(cfg, random_controller(cfg), 5, seed=1)
    assert st.invalid.sum() == 0 and st.maintenances.sum() > 0


def test_with_two_technicians_the_optimum_strictly_beats_the_best_thresholds():
    """A fast and a slow technician: the optimum picks by age and job, which thresholds cannot."""
    cfg = load_config(repair_times=[[2, 3], [1, 4]])
    model = build_model(cfg)
    v_opt = exact_start_value(model, optimal_policy(cfg)[0])
    best = search_thresholds(cfg)
    assert v_opt == pytest.approx(12.0287, abs=1e-3)
    assert best.value == pytest.approx(11.8956, abs=1e-3)
    assert v_opt > best.value + 0.1
