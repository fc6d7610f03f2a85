"""FrozenLake: the model equals Gymnasium's FrozenLake-v1; the env samples exactly from it."""

import gymnasium
import numpy as np
import pytest
from gymnasium.envs.toy_text.frozen_lake import generate_random_map

from bellmanrl.envs import make, make_mdp
from bellmanrl.envs.frozen_lake import random_map
from bellmanrl.errors import ConfigError
from bellmanrl.mdp import TabularMDP, parse_policy


def gym_model(**kwargs) -> TabularMDP:
    g = gymnasium.make("FrozenLake-v1", **kwargs).unwrapped
    return TabularMDP.from_gymnasium(g.P, g.observation_space.n, g.action_space.n, 1.0, initial=g.initial_state_distrib)


def assert_same_model(a: TabularMDP, b: TabularMDP):
    assert (a.n_states, a.n_actions) == (b.n_states, b.n_actions)
    np.testing.assert_allclose(a.P_dense(), b.P_dense(), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(a.R_dense(), b.R_dense())
    np.testing.assert_array_equal(a.terminal, b.terminal)
    np.testing.assert_array_equal(a.initial, b.initial)


@pytest.mark.parametrize("map_name", ["4x4", "8x8"])
@pytest.mark.parametrize("slippery", [True, False])
def test_model_equals_gymnasium(map_name, slippery):
    ours = make_mdp("bellmanrl/FrozenLake-v0", map_name=map_name, is_slippery=slippery)
    assert_same_model(ours, gym_model(map_name=map_name, is_slippery=slippery))


def test_custom_map_and_success_rate_equal_gymnasium():
    desc = ["SFFH", "FFHF", "HFFG"]
    ours = make_mdp("bellmanrl/FrozenLake-v0", desc=desc, success_rate=0.6)
    assert_same_model(ours, gym_model(desc=desc, success_rate=0.6))
    sched = (2.0, -1.0, 0.5)  # goal, hole, frozen
    assert_same_model(make_mdp("bellmanrl/FrozenLake-v0", desc=desc, reward_schedule=sched),
                      gym_model(desc=desc, reward_schedule=sched))
    # one string with commas is the same map
    assert_same_model(make_mdp("bellmanrl/FrozenLake-v0", desc="SFFH,FFHF,HFFG", success_rate=0.6), ours)


def test_random_map_is_gymnasiums_and_solvable():
    for seed in (0, 1, 7):
        assert list(random_map(6, 0.7, seed)) == generate_random_map(6, 0.7, seed=seed)
    mdp = make_mdp("bellmanrl/FrozenLake-v0", map_name="random", size=10, p=0.6, map_seed=3)
    assert mdp.n_states == 100 and mdp.layout.cells == random_map(10, 0.6, 3)
    with pytest.raises(ConfigError, match="p"):
        make_mdp("bellmanrl/FrozenLake-v0", map_name="random", p=0.0)


def test_hand_numbers_of_the_4x4_slippery_model():
    m = make_mdp("bellmanrl/FrozenLake-v0")
    # state 14 (row 3, col 2), action right (2): right to the goal 15, up to 10, down bumps to 14.
    assert m.P_dense()[14, 2, 15] == pytest.approx(1 / 3)
    assert m.P_dense()[14, 2, 10] == pytest.approx(1 / 3)
    assert m.P_dense()[14, 2, 14] == pytest.approx(1 / 3)
    assert m.r_sa[14, 2] == pytest.approx(1 / 3)
    assert m.terminal.nonzero()[0].tolist() == [5, 7, 11, 12, 15]
    assert m.action_labels == ("left", "down", "right", "up")
    assert parse_policy("LDRU" * 4, m).tolist() == [0, 1, 2, 3] * 4


def test_lecture_evaluation_example():
    """gamma = 1, synchronous evaluation: down in 14, right in 13 -> v1(14)=1/3, v2(14)=4/9, v2(13)=1/9."""
    m = make_mdp("bellmanrl/FrozenLake-v0", gamma=1.0)
    pi = np.zeros(16, dtype=int)
    pi[14], pi[13] = 1, 2
    v1 = m.bellman_expectation(np.zeros(16), pi)
    v2 = m.bellman_expectation(v1, pi)
    assert v1[14] == pytest.approx(1 / 3) and v2[14] == pytest.approx(4 / 9) and v2[13] == pytest.approx(1 / 9)


def test_samples_follow_the_model():
    """Empirical transition frequencies from (s=14, right) and (s=0, down) match P within 4 sigma."""
    env = make("bellmanrl/FrozenLake-v0").unwrapped
    env.reset(seed=123)
    P = env.mdp.P_dense()
    n = 6000
    for s, a in [(14, 2), (0, 1)]:
        counts = np.zeros(16)
        for _ in range(n):
            env.s = s
            s2, r, term, trunc, info = env.step(a)
            counts[s2] += 1
            assert info["prob"] == pytest.approx(P[s, a, s2])
            assert r == (1.0 if s2 == 15 else 0.0) and term == (s2 in (5, 7, 11, 12, 15))
        p = P[s, a]
        assert np.all(np.abs(counts / n - p) <= 4 * np.sqrt(p * (1 - p) / n) + 1e-12)


def test_same_seed_same_trajectory():
    def run(seed):
        env = make("bellmanrl/FrozenLake-v0", map_name="8x8")
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(200):
            obs, r, term, trunc, _ = env.step(int(rng.integers(4)))
            out.append(obs)
            if term or trunc:
                obs, _ = env.reset()
                out.append(-1)
        return out

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_render_text_and_rgb():
    env = make("bellmanrl/FrozenLake-v0", render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert text.count("\n") == 4 and "H" in text and "G" in text and "\x1b[" in text  # agent highlighted
    env.step(2)
    assert env.render().startswith("  (Right)\n")
    env = make("bellmanrl/FrozenLake-v0", map_name="8x8", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (256, 256, 3) and img.dtype == np.uint8
    assert tuple(img[16, 16]) == (220, 30, 30)  # the agent's disc at the start cell
    assert tuple(img[8 * 32 - 16, 8 * 32 - 16]) == (255, 200, 40)  # the goal cell


def test_bad_maps_are_config_errors():
    with pytest.raises(ConfigError, match="no start"):
        make_mdp("bellmanrl/FrozenLake-v0", desc=["FFF", "FHG"])
    with pytest.raises(ConfigError, match="equal lengths"):
        make_mdp("bellmanrl/FrozenLake-v0", desc=["SFF", "FG"])
    with pytest.raises(ConfigError, match="map_name"):
        make_mdp("bellmanrl/FrozenLake-v0", map_name="5x5")
