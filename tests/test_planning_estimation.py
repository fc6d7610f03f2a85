"""Learn the model, then solve it: count-based estimates, by hand and against the true model."""

import json

import numpy as np
import pytest

from bellmanrl.cli.main import main
from bellmanrl.envs import make_mdp
from bellmanrl.errors import ConfigError, ModelFileError
from bellmanrl.mdp.io import load_model
from bellmanrl.planning import value_iteration
from bellmanrl.planning.model_estimation import (
    END_STATE,
    compare_on_true_model,
    estimate_from_episodes,
    estimate_from_samples,
    estimate_model,
    sample_transitions,
)
from bellmanrl.tabular.offline import parse_episodes


def test_counts_by_hand():
    forest = load_model("examples/models/forest.toml")
    # (young, wait) seen 4 times: 3 to middle (rewards 0, 0, 3), 1 to young (reward 1)
    s = [0, 0, 0, 0, 2]
    a = [0, 0, 0, 0, 1]
    r = [0.0, 0.0, 3.0, 1.0, 2.0]
    s2 = [1, 1, 1, 0, 0]
    est = estimate_model(s, a, r, s2, forest)
    P, R = est.mdp.P_dense(), est.mdp.R_dense()
    np.testing.assert_allclose(P[0, 0], [0.25, 0.75, 0.0])
    assert R[0, 0, 1] == pytest.approx(1.0) and R[0, 0, 0] == pytest.approx(1.0)
    assert est.mdp.r_sa[0, 0] == pytest.approx(0.25 * 1 + 0.75 * 1)
    assert est.counts[0, 0] == 4 and est.counts[2, 1] == 1 and est.n_transitions == 5
    # never tried: a self-loop paying nothing
    assert est.unvisited.sum() == 4 and est.unvisited[1, 0]
    np.testing.assert_array_equal(P[1, 0], [0, 1, 0])
    assert est.mdp.r_sa[1, 0] == 0.0
    assert "4 non-terminal pair(s) never tried" in est.summary()
    with pytest.raises(ConfigError, match="out of range"):
        estimate_model([0], [5], [0.0], [0], forest)


def test_sampling_is_seeded_and_converges_to_the_model():
    lake = make_mdp("bellmanrl/FrozenLake-v0", gamma=0.99)
    a = sample_transitions(lake, 20, np.random.default_rng(1))
    b = sample_transitions(lake, 20, np.random.default_rng(1))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    big = estimate_from_samples(lake, 4000, seed=0)
    open_ = ~lake.terminal
    assert np.abs(big.mdp.P_dense() - lake.P_dense())[open_].max() < 0.03
    assert (big.counts[open_] == 4000).all() and big.unvisited.sum() == 0
    # the estimate's greedy policy is optimal on the true model once the estimate is good
    c = compare_on_true_model(value_iteration(big.mdp, epsilon=1e-8).policy, lake)
    assert c["max_gap"] < 1e-9 and c["start_value"] == pytest.approx(c["start_optimum"], abs=1e-9)
    # one sample per pair is not enough: the greedy policy loses value
    small = estimate_from_samples(lake, 1, seed=0)
    c1 = compare_on_true_model(value_iteration(small.mdp, epsilon=1e-8).policy, lake)
    assert c1["start_value"] < c1["start_optimum"] - 0.1


def test_estimate_from_episodes_adds_the_end_state():
    chain = load_model("examples/models/forest.toml")
    episodes = parse_episodes([
        [["young", "wait", 0], ["middle", "wait", 0], ["old", "cut", 2]],
        [["middle", "cut", 1]],
    ])
    est = estimate_from_episodes(episodes, chain, source="test")
    assert est.mdp.n_states == 4 and est.mdp.state_labels[-1] == END_STATE and est.mdp.terminal[-1]
    P = est.mdp.P_dense()
    assert P[0, 0, 1] == 1.0 and P[1, 0, 2] == 1.0 and P[2, 1, 3] == 1.0 and P[1, 1, 3] == 1.0
    assert est.mdp.r_sa[2, 1] == 2.0 and est.mdp.r_sa[1, 1] == 1.0
    assert est.n_transitions == 4 and "2 episodes from test" in est.source
    with pytest.raises(ModelFileError, match="episode 1, step 2: unknown state 'ancient'"):
        estimate_from_episodes(parse_episodes([[["young", "wait", 0], ["ancient", "cut", 1]]]), chain)
    with pytest.raises(ModelFileError, match="needs the action"):
        estimate_from_episodes(parse_episodes([[["young", 0]]]), chain)


def test_cli_from_samples_and_from_episodes(tmp_path, capsys):
    code = main(["solve", "bellmanrl/FrozenLake-v0", "--gamma", "0.99", "--from-samples", "200", "--seed", "0"])
    out = capsys.readouterr().out
    assert code == 0
    assert "model estimated from 8800 transitions (200 samples per (s, a), seed 0)" in out
    assert "on the true model: greedy policy of the estimate V_pi(start) = 0.542026" in out
    f = tmp_path / "episodes.json"
    f.write_text(json.dumps([[["young", "wait", 0], ["middle", "wait", 0], ["old", "wait", 4]],
                             [["young", "cut", 0], ["young", "wait", 0], ["middle", "cut", 1]]]))
    code = main(["solve", "examples/models/forest.toml", "--from-episodes", str(f), "--algo", "policy-iteration",
                 "--json"])
    d = json.loads(capsys.readouterr().out)
    assert code == 0
    assert d["estimate"]["transitions"] == 6 and d["n_states"] == 4 and d["state_labels"][-1] == "end"
    assert "start_optimum" in d["on_true_model"]
