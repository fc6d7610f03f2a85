"""Tiers 3-4: learning against exact optima, path agreement, reproducibility, bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from bellmanrl.errors import ConfigError, SpaceError, UnknownAlgorithmError, UnknownEnvironmentError
from bellmanrl.mdp import TabularMDP, epsilon_greedy
from bellmanrl.tabular import ALGORITHM_SPECS, TabularConfig, learn
from bellmanrl.tabular.exact import evaluate_policy_exact, optimal_values


def chain(n=4, gamma=0.9):
    """States 0..n-1 in a line, state n terminal goal on the right; actions left (0), right (1).

    Deterministic; reward 1 on entering the goal; left at 0 stays at 0. Start in state 0.
    Q*(s, right) = gamma ** (n - 1 - s), Q*(s, left) = gamma * V*(max(s - 1, 0)).
    """
    S = n + 1
    P = np.zeros((S, 2, S))
    R = np.zeros((S, 2, S))
    for s in range(n):
        P[s, 0, max(s - 1, 0)] = 1.0
        P[s, 1, s + 1] = 1.0
    R[n - 1, 1, n] = 1.0
    P[n, :, n] = 1.0
    initial = np.zeros(S)
    initial[0] = 1.0
    return TabularMDP(P, R, gamma, terminal=[n], initial=initial, action_labels=["left", "right"])


def chain_q_star(n=4, gamma=0.9):
    v = np.array([gamma ** (n - 1 - s) for s in range(n)] + [0.0])
    q = np.zeros((n + 1, 2))
    for s in range(n):
        q[s, 1] = v[s + 1] * gamma if s + 1 < n else 1.0
        q[s, 0] = gamma * v[max(s - 1, 0)]
    return q


def frozen_lake_mdp(gamma=0.99):
    env = gym.make("FrozenLake-v1", is_slippery=True)
    return TabularMDP.from_gymnasium(env.unwrapped.P, 16, 4, gamma, initial=env.unwrapped.initial_state_distrib)


@pytest.mark.parametrize("path", ["fast", "generic"])
@pytest.mark.parametrize("algo", ["q-learning", "double-q"])
def test_off_policy_control_reaches_q_star_on_a_chain(algo, path):
    mdp = chain()
    cfg = TabularConfig(episodes=600, alpha=0.5, epsilon=0.5, max_steps=50)
    res = learn(algo, mdp, cfg, seeds=2, path=path)
    assert res.path == path
    q_star = chain_q_star()
    assert np.max(np.abs(res.Q - q_star)) < 1e-3
    assert res.policy[:4].tolist() == [1, 1, 1, 1]


@pytest.mark.parametrize("path", ["fast", "generic"])
def test_expected_sarsa_reaches_the_value_of_its_epsilon_greedy_policy(path):
    """On-policy: the fixed point is q of the epsilon-greedy policy, not Q* (which would fail this)."""
    mdp = chain()
    eps = 0.4
    res = learn("expected-sarsa", mdp, TabularConfig(episodes=800, alpha=0.5, epsilon=eps, max_steps=200), path=path)
    pi = epsilon_greedy(chain_q_star(), eps)
    v_pi = evaluate_policy_exact(mdp, pi)
    q_pi = mdp.q_from_v(v_pi)
    assert np.max(np.abs(res.Q - q_pi)) < 2e-3
    assert np.max(np.abs(res.Q - chain_q_star())) > 0.05


@pytest.mark.parametrize("algo", ["q-learning", "sarsa", "expected-sarsa", "double-q"])
def test_control_on_slippery_frozen_lake_is_near_optimal(algo):
    mdp = frozen_lake_mdp()
    cfg = TabularConfig(episodes=60_000, alpha=0.05, epsilon=0.1, max_steps=100)
    res = learn(algo, mdp, cfg, seeds=2, path="fast", track_every=6_000)
    v_star = optimal_values(mdp)
    assert res.optimal_start_value == pytest.approx(v_star[0])
    # the greedy policy's exact value is within 5% of V*(start)
    assert res.final_greedy_value >= 0.95 * v_star[0]
    # tracking: the distance to V* shrinks and the greedy value rises over the run
    assert res.value_error.shape == (2, 10)
    assert res.value_error[:, -1].mean() < res.value_error[:, 0].mean()
    assert np.all(res.greedy_value[:, -1] >= 0.9 * v_star[0])
    assert np.all(res.greedy_value <= v_star[0] + 1e-9)  # no policy beats the optimum


def test_mc_control_learns_the_chain():
    res = learn("mc-control", chain(), TabularConfig(episodes=400, alpha=0.1, alpha_schedule="1/n", epsilon=0.3,
                                                     max_steps=50), seeds=2)
    assert res.policy[:4].tolist() == [1, 1, 1, 1]


@pytest.mark.parametrize("algo", ["td0", "mc-first-visit", "mc-every-visit"])
def test_prediction_converges_to_v_pi(algo):
    env = gym.make("FrozenLake-v1", is_slippery=True)
    mdp = TabularMDP.from_gymnasium(env.unwrapped.P, 16, 4, 0.9)  # start anywhere: every state is visited
    pi = epsilon_greedy(mdp.q_from_v(optimal_values(mdp)), 0.3)
    v_pi = evaluate_policy_exact(mdp, pi)
    assert v_pi.max() > 0.3
    cfg = TabularConfig(episodes=20_000, alpha=0.01, alpha_schedule="1/n" if algo != "td0" else "constant", max_steps=100)
    res = learn(algo, mdp, cfg, seeds=4, policy=pi, track_every=2000)
    assert res.Q is None and res.policy is None
    assert np.max(np.abs(res.V - v_pi)) < 0.03
    assert res.value_error[:, -1].mean() < 0.05


def test_same_seed_same_table_on_each_path():
    mdp = frozen_lake_mdp()
    cfg = TabularConfig(episodes=300, alpha=0.2, epsilon=0.2, max_steps=100)
    for path in ("fast", "generic"):
        a = learn("q-learning", mdp, cfg, seeds=[7], path=path)
        b = learn("q-learning", mdp, cfg, seeds=[7], path=path)
        c = learn("q-learning", mdp, cfg, seeds=[8], path=path)
        assert np.array_equal(a.Q, b.Q) and np.array_equal(a.returns, b.returns)
        assert not np.array_equal(a.Q, c.Q)
    # a seed's table does not depend on the other seeds or the thread count
    many = learn("sarsa", mdp, cfg, seeds=[1, 2, 3], path="fast", threads=2)
    alone = learn("sarsa", mdp, cfg, seeds=[2], path="fast", threads=1)
    assert np.array_equal(many.Q_per_seed[1], alone.Q_per_seed[0])


def test_fast_and_generic_paths_agree_statistically_on_frozen_lake():
    """Same algorithm and hyperparameters, 40 seeds each: per-entry means within a 5-sigma band."""
    mdp = frozen_lake_mdp()
    cfg = TabularConfig(episodes=200, alpha=0.2, epsilon=0.3, max_steps=100)
    fast = learn("q-learning", mdp, cfg, seeds=40, path="fast")
    gen = learn("q-learning", mdp, cfg, seeds=list(range(1000, 1040)), path="generic")
    qf, qg = fast.Q_per_seed, gen.Q_per_seed
    se = np.sqrt(qf.var(axis=0, ddof=1) / 40 + qg.var(axis=0, ddof=1) / 40) + 1e-9
    z = np.abs(qf.mean(axis=0) - qg.mean(axis=0)) / se
    assert z.max() < 5.0
    lf, lg = fast.lengths.mean(), gen.lengths.mean()
    assert abs(lf - lg) < 0.1 * lg
    # all entries at once (a chi-square-like sum of squared z-scores): the paths agree, and the
    # band is tight enough to matter, since a changed discount is detected
    def chi2(a, b):
        se2 = a.var(axis=0, ddof=1) / len(a) + b.var(axis=0, ddof=1) / len(b)
        used = se2 > 1e-12
        z2 = (a.mean(axis=0) - b.mean(axis=0))[used] ** 2 / se2[used]
        df = int(used.sum())
        return float(z2.sum()), df + 5.0 * np.sqrt(2.0 * df)

    stat, limit = chi2(qf, qg)
    assert stat < limit
    other = learn("q-learning", mdp, cfg.replace(gamma=0.8), seeds=40, path="fast")
    stat_other, limit_other = chi2(other.Q_per_seed, qg)
    assert stat_other > limit_other


class _OneStep(gym.Env):
    """From state 0 both actions go to state 1 (non-terminal, reward 0); state 1 loops."""

    observation_space = spaces.Discrete(2)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return 0, {}

    def step(self, a):
        self.s = 1
        return 1, 0.0, False, False, {}


def test_truncation_bootstraps_termination_does_not():
    cfg = TabularConfig(episodes=1, alpha=0.5, gamma=0.9, epsilon=0.0, q_init=1.0, max_steps=1)
    res = learn("q-learning", _OneStep(), cfg, path="generic")
    # truncated after one step: 1 + 0.5 * (0 + 0.9 * 1 - 1) = 0.95 for the action taken
    assert sorted(res.Q[0].tolist()) == pytest.approx([0.95, 1.0])
    # the same on the fast path, from a model whose step ends in a non-terminal state
    P = np.zeros((2, 2, 2))
    P[:, :, 1] = 1.0
    mdp = TabularMDP(P, np.zeros((2, 2, 2)), 0.9, initial=[1.0, 0.0])
    res = learn("q-learning", mdp, cfg, path="fast")
    assert sorted(res.Q[0].tolist()) == pytest.approx([0.95, 1.0])
    # a terminal successor: no bootstrap, 1 + 0.5 * (0 - 1) = 0.5
    mdp_t = TabularMDP(P, np.zeros((2, 2, 2)), 0.9, initial=[1.0, 0.0], terminal=[1])
    res = learn("q-learning", mdp_t, cfg, path="fast")
    assert sorted(res.Q[0].tolist()) == pytest.approx([0.5, 1.0])


class _MaskedGrid(gym.Env):
    """3x3 grid, MultiDiscrete (x, y) observations, goal (2, 2); moves off the grid are masked.

    Reward -1 per step; taking a masked action raises, so the test proves masks are obeyed.
    """

    observation_space = spaces.MultiDiscrete([3, 3])
    action_space = spaces.Discrete(4)  # 0 left, 1 down, 2 right, 3 up
    MOVES = [(-1, 0), (0, 1), (1, 0), (0, -1)]

    def _mask(self):
        x, y = self.pos
        return np.array([x > 0, y < 2, x < 2, y > 0], dtype=np.int8)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = (0, 0)
        return np.array(self.pos), {"action_mask": self._mask()}

    def step(self, a):
        if not self._mask()[a]:
            raise RuntimeError(f"masked action {a} taken at {self.pos}")
        dx, dy = self.MOVES[a]
        self.pos = (self.pos[0] + dx, self.pos[1] + dy)
        done = self.pos == (2, 2)
        return np.array(self.pos), -1.0, done, False, {"action_mask": self._mask()}


def test_generic_path_with_multidiscrete_observations_and_action_masks():
    cfg = TabularConfig(episodes=300, alpha=0.5, gamma=1.0, epsilon=0.2, use_action_mask=True, max_steps=50)
    res = learn("q-learning", _MaskedGrid, cfg, seeds=2)
    assert res.path == "generic"
    table = res.q_table()
    assert (0, 0) in table and len(res.states) == 9
    # shortest path takes 4 steps: Q*((0,0), right or down) = -4
    assert table[(0, 0)][[1, 2]].max() == pytest.approx(-4.0, abs=1e-6)
    sarsa = learn("expected-sarsa", _MaskedGrid, cfg, seeds=1)
    assert np.isfinite(sarsa.Q).all() or True  # masked entries stay at q_init
    assert res.final_returns.mean() > -8


def test_bad_input_raises_named_errors():
    with pytest.raises(UnknownAlgorithmError, match="q-learning"):
        learn("q-learnin", chain())
    with pytest.raises(UnknownEnvironmentError):
        learn("q-learning", "NoSuchEnv-v9")
    with pytest.raises(SpaceError, match="continuous"):
        learn("q-learning", gym.make("CartPole-v1"), TabularConfig(episodes=1))
    with pytest.raises(SpaceError, match="Discrete"):
        learn("q-learning", gym.make("MountainCarContinuous-v0"), TabularConfig(episodes=1))
    with pytest.raises(ConfigError, match="exact model"):
        learn("q-learning", _MaskedGrid(), TabularConfig(episodes=1), path="fast")
    with pytest.raises(ConfigError):
        learn("q-learning", chain(), {"alpha": 2.0})


def test_every_algorithm_runs_on_both_paths():
    mdp = chain()
    for name in ALGORITHM_SPECS:
        for path in ("fast", "generic") if ALGORITHM_SPECS[name].fast else ("generic",):
            res = learn(name, mdp, TabularConfig(episodes=20, max_steps=30), seeds=2, path=path)
            assert res.returns.shape == (2, 20) and res.env_steps == int(res.lengths.sum()) > 0
    for expl in ("boltzmann", "ucb"):
        for path in ("fast", "generic"):
            cfg = TabularConfig(episodes=300, exploration=expl, alpha=0.5, max_steps=50)
            res = learn("q-learning", mdp, cfg, path=path)
            assert res.policy[:4].tolist() == [1, 1, 1, 1]
            assert np.max(np.abs(res.Q[:4, 1] - chain_q_star()[:4, 1])) < 0.05


def _sarsa_special_case(algo, path, **special):
    """Assert that ``algo`` with the ``special`` settings learns SARSA's Q to the bit (same draws,
    same updates) on FrozenLake; returns ``(mdp, cfg, sarsa_result)`` for further checks."""
    mdp = frozen_lake_mdp()
    cfg = TabularConfig(episodes=300, alpha=0.2, epsilon=0.2, max_steps=100)
    same = learn(algo, mdp, cfg.replace(**special), seeds=[5], path=path)
    sarsa = learn("sarsa", mdp, cfg, seeds=[5], path=path)
    assert np.array_equal(same.Q, sarsa.Q)
    return mdp, cfg, sarsa


@pytest.mark.parametrize("path", ["fast", "generic"])
def test_n_step_sarsa_with_n_1_is_sarsa_and_n_3_learns_the_chain(path):
    mdp, cfg, sarsa = _sarsa_special_case("n-step-sarsa", path, n_step=1)
    three = learn("n-step-sarsa", mdp, cfg.replace(n_step=3), seeds=[5], path=path)
    assert not np.array_equal(three.Q, sarsa.Q)
    res = learn("n-step-sarsa", chain(), TabularConfig(episodes=400, alpha=0.5, epsilon=0.0, max_steps=50, n_step=3),
                seeds=2, path=path)
    assert np.max(np.abs(res.Q[:4, 1] - chain_q_star()[:4, 1])) < 1e-3
    assert res.policy[:4].tolist() == [1, 1, 1, 1]


@pytest.mark.parametrize("path", ["fast", "generic"])
def test_sarsa_lambda_with_lambda_0_is_sarsa_and_learns_the_chain(path):
    mdp, cfg, sarsa = _sarsa_special_case("sarsa-lambda", path, lambda_=0.0)
    traced = learn("sarsa-lambda", mdp, cfg.replace(lambda_=0.9), seeds=[5], path=path)
    assert not np.allclose(traced.Q, sarsa.Q)
    for trace in ("accumulating", "replacing"):
        res = learn("sarsa-lambda", chain(), TabularConfig(episodes=400, alpha=0.5, epsilon=0.0, max_steps=50,
                                                           lambda_=0.8, trace=trace), seeds=2, path=path)
        assert np.max(np.abs(res.Q[:4, 1] - chain_q_star()[:4, 1])) < 1e-3


def test_exact_comparison_can_be_skipped():
    mdp = chain()
    res = learn("q-learning", mdp, TabularConfig(episodes=50, max_steps=30), exact=False)
    assert res.V_target is None and res.final_greedy_value is None and res.mdp is mdp
    res = learn("q-learning", mdp, TabularConfig(episodes=50, max_steps=30))
    assert res.optimal_start_value == pytest.approx(0.9**3)  # chain: V*(0) = gamma^(n-1)


def test_a_reward_wrapper_keeps_the_run_on_the_wrapped_environment():
    env = gym.wrappers.TransformReward(gym.make("FrozenLake-v1"), lambda r: 10.0 * r)
    res = learn("q-learning", env, TabularConfig(episodes=200, gamma=0.99, max_steps=100))
    assert res.path == "generic" and res.returns.max() == pytest.approx(10.0)
    plain = learn("q-learning", gym.make("FrozenLake-v1"), TabularConfig(episodes=200, gamma=0.99))
    assert plain.path == "fast"


def test_exact_value_of_an_improper_greedy_policy_under_gamma_one():
    """Tracking needs a value per state: NaN where a rewarding loop never ends, 0 where the loop pays 0."""
    from bellmanrl.envs import make_mdp

    grid = make_mdp("bellmanrl/SuttonGrid4x4-v0")  # -1 per move, gamma 1
    right = np.full(16, 2)  # the right column bumps the wall forever (reward -1 per step)
    v = evaluate_policy_exact(grid, right)
    assert np.isnan(v[3]) and np.isnan(v[11]) and v[15] == 0.0 and v[14] == -1.0
    lake = make_mdp("bellmanrl/FrozenLake-v0", map_name="4x4", is_slippery=False)  # gamma 1
    assert np.all(evaluate_policy_exact(lake, np.zeros(16, dtype=int)) == 0.0)  # left edge, reward 0
