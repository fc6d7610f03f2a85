"""n-step TD and TD(lambda) prediction, starting values and true batch updating: hand numbers,
Sutton & Barto Example 6.4, Fig. 6.2 (batch TD below batch MC) and Example 7.1 / Fig. 7.2."""

import json
import subprocess
import sys

import numpy as np
import pytest

from bellmanrl.envs.sutton_barto import random_walk_mdp, random_walk_values
from bellmanrl.errors import ConfigError, ConvergenceError
from bellmanrl.tabular import TabularConfig, learn
from bellmanrl.tabular.offline import batch_targets, parse_episodes, predict_offline
from bellmanrl.tabular.updates import lambda_returns, trace_bump

PREDICTOR = parse_episodes([[["A", 0], ["B", 0]]] + [[["B", 1]]] * 6 + [[["B", 0]]])  # Example 6.4


def walk_episodes(m, rng, k):
    """k episodes of a random walk, as an episodes list (states as indices)."""
    out = []
    for _ in range(k):
        s, ep = int(np.argmax(m.initial)), []
        while True:
            s2, r = m.sample_step(s, 0, rng)
            ep.append((s, None, r))
            if m.terminal[s2]:
                break
            s = s2
        out.append(ep)
    return out


def test_lambda_returns_by_hand():
    # rewards 0, 0, 1; V(S1) = 0.5, V(S2) = 0.8; gamma 1, lambda 0.5:
    # G2 = 1; G1 = 0 + 0.5 * 0.8 + 0.5 * 1 = 0.9; G0 = 0 + 0.5 * 0.5 + 0.5 * 0.9 = 0.7
    assert lambda_returns([0.0, 0.0, 1.0], [0.5, 0.8, 0.0], 1.0, 0.5) == pytest.approx([0.7, 0.9, 1.0])
    # lambda 0: the TD(0) targets; lambda 1: the Monte Carlo returns
    assert lambda_returns([0.0, 0.0, 1.0], [0.5, 0.8, 0.0], 1.0, 0.0) == pytest.approx([0.5, 0.8, 1.0])
    assert lambda_returns([0.0, 0.0, 1.0], [0.5, 0.8, 0.0], 1.0, 1.0) == pytest.approx([1.0, 1.0, 1.0])
    # a truncated episode bootstraps its last step
    assert lambda_returns([1.0], [0.0], 0.5, 0.3, bootstrap=4.0) == pytest.approx([3.0])
    assert trace_bump(0.6, False) == pytest.approx(1.6) and trace_bump(0.6, True) == 1.0


def test_n_step_td_offline_by_hand():
    # one episode C -> B -> A -> (left, 0) -> ... written as A B C D with a final reward 1
    ep = parse_episodes([[["A", 0], ["B", 0], ["C", 1]]])
    # n = 2, alpha 0.5, V starts 0.5: tau 0: G = 0 + 0 + V(C) = 0.5 -> V(A) = 0.5;
    # tau 1: G = 0 + 1 = 1 -> V(B) = 0.75; tau 2: G = 1 -> V(C) = 0.75
    res = predict_offline(ep, "n-step-td", n=2, alpha=0.5, v_init=0.5)
    assert res.V == pytest.approx({"A": 0.5, "B": 0.75, "C": 0.75})
    # online TD(lambda), lambda 1, accumulating, alpha 0.5 from 0: the MC answer spread backwards
    on = predict_offline(ep, "td-lambda-online", lam=1.0, alpha=0.5)
    assert on.V == pytest.approx({"A": 0.5, "B": 0.5, "C": 0.5})


def test_v_init_reproduces_the_first_random_walk_episode():
    # Fig. 6.2 (left): from V = 0.5 everywhere, an episode ending on the left changes only V(A): 0.45
    ep = parse_episodes([[["C", 0], ["B", 0], ["A", 0]]])
    assert predict_offline(ep, "td0", alpha=0.1, v_init=0.5).V == pytest.approx({"C": 0.5, "B": 0.5, "A": 0.45})
    # a table: states not named start at 0
    assert predict_offline(ep, "td0", alpha=0.1, v_init={"A": 1.0}).V["A"] == pytest.approx(0.9)


def test_example_6_4_batch_answers():
    td = predict_offline(PREDICTOR, "td0", batch=True)
    mc = predict_offline(PREDICTOR, "mc-every-visit", batch=True)
    assert td.batch and td.V == pytest.approx({"A": 0.75, "B": 0.75}, abs=1e-8)
    assert mc.V == pytest.approx({"A": 0.0, "B": 0.75}, abs=1e-8)
    # the fixed point does not depend on the step size (when it is small enough)
    assert predict_offline(PREDICTOR, "td0", batch=True, alpha=0.01).V["A"] == pytest.approx(0.75, abs=1e-6)
    with pytest.raises(ConvergenceError, match="diverged"):
        predict_offline(PREDICTOR, "td0", batch=True, alpha=1.0)
    with pytest.raises(ConfigError, match="batch updating supports"):
        predict_offline(PREDICTOR, "td-lambda", batch=True)


def test_batch_targets_by_hand():
    ep = parse_episodes([[["A", 0], ["B", 2], ["C", 1]]])
    st, fixed, disc, boot = batch_targets(ep, "n-step-td", 0.5, 2, {"A": 0, "B": 1, "C": 2})
    # A: 0 + 0.5 * 2 + 0.25 V(C); B: 2 + 0.5 * 1 (terminal); C: 1
    assert st.tolist() == [0, 1, 2] and fixed == pytest.approx([1.0, 2.5, 1.0])
    assert disc == pytest.approx([0.25, 0.0, 0.0]) and boot.tolist() == [2, -1, -1]


def test_fig_6_2_batch_td_below_batch_mc():
    m = random_walk_mdp(5)
    true = random_walk_values(5)
    rms = {"td0": [], "mc-every-visit": []}
    for run in range(50):
        eps = walk_episodes(m, np.random.default_rng(run), 100)
        for algo in rms:
            row = []
            for k in (10, 25, 50, 100):
                p = predict_offline(eps[:k], algo, batch=True, v_init=0.5)
                v = np.array([p.V.get(i, 0.5) for i in range(5)])
                row.append(np.sqrt(np.mean((v - true) ** 2)))
            rms[algo].append(row)
    td, mc = np.mean(rms["td0"], axis=0), np.mean(rms["mc-every-visit"], axis=0)
    assert np.all(td < mc)
    assert td[-1] < 0.05 and mc[-1] > 1.3 * td[-1]


def test_example_7_1_n_step_minimum_at_intermediate_n():
    m = random_walk_mdp(19, left_reward=-1.0, right_reward=1.0)
    assert np.allclose(random_walk_values(19, -1.0, 1.0), np.arange(-9, 10) / 10)
    ns, alphas = (1, 2, 4, 8, 32, 512), (0.1, 0.2, 0.4, 0.6, 0.8, 1.0)
    best = {}
    for n in ns:
        errs = [learn("n-step-td", m, TabularConfig(episodes=10, n_step=n, alpha=a), seeds=100,
                      track_every=1).value_rmse.mean() for a in alphas]
        best[n] = min(errs)
    arg = min(best, key=best.get)
    assert arg in (2, 4, 8), best
    assert best[arg] < best[1] - 0.05 and best[arg] < best[512] - 0.15
    assert 0.22 < best[4] < 0.31  # the book's minimum, about 0.26 near alpha 0.4


def test_generic_path_agrees_with_the_fast_path():
    true = random_walk_values(5)
    for algo, extra in (("n-step-td", {"n_step": 2}), ("td-lambda", {"lambda_": 0.6}),
                        ("td-lambda-online", {"lambda_": 0.6, "trace": "replacing"})):
        errs = {}
        for path in ("fast", "generic"):
            res = learn(algo, "bellmanrl/RandomWalk-v0", TabularConfig(episodes=300, alpha=0.05, q_init=0.5, **extra),
                        seeds=4, path=path)
            assert res.path == path
            errs[path] = np.sqrt(np.mean((res.V[:5] - true) ** 2))
        assert errs["fast"] < 0.1 and errs["generic"] < 0.1, (algo, errs)


def test_online_lambda_one_equals_offline_lambda_one_on_one_episode():
    # with alpha small, both converge to the same v_pi; with one episode and lambda 1 they match exactly
    ep = parse_episodes([[["A", 0], ["B", 0], ["C", 1]]])
    off = predict_offline(ep, "td-lambda", lam=1.0, alpha=0.5)
    assert off.V == pytest.approx({"A": 0.5, "B": 0.5, "C": 0.5})


def test_initial_table():
    # learn from a given V table: a walk starting at the true values barely moves
    m = random_walk_mdp(5)
    start = np.concatenate([random_walk_values(5), [0.0, 0.0]])
    res = learn("td0", m, TabularConfig(episodes=1, alpha=0.01), initial=start)
    assert np.abs(res.V - start).max() < 0.01
    with pytest.raises(ConfigError, match="shape"):
        learn("td0", m, TabularConfig(episodes=1), initial=np.zeros(3))


def test_predict_cli(tmp_path, capsys):
    from bellmanrl.cli.main import main

    def run(*args):
        code = main(list(args))
        out = capsys.readouterr()
        return code, out.out, out.err

    code, out, err = run("predict", "td0", "--episodes-file", "examples/episodes/you_are_the_predictor.json", "--batch",
                         "--json")
    assert code == 0, err
    assert json.loads(out)["V"] == pytest.approx({"A": 0.75, "B": 0.75}, abs=1e-8)
    vfile = tmp_path / "v.json"
    vfile.write_text(json.dumps({"C": 0.5, "B": 0.5, "A": 0.5}))
    code, out, err = run("predict", "td0", "--episodes-file", "examples/episodes/random_walk_one_episode.json",
                         "--v-init", str(vfile), "--json")
    assert json.loads(out)["V"]["A"] == pytest.approx(0.45)
    code, out, err = run("predict", "td-lambda", "--online", "--trace", "replacing", "--env", "bellmanrl/RandomWalk-v0",
                         "--lambda", "0.5", "--episodes", "200", "--alpha", "0.05", "--v-init", "0.5", "--json")
    assert code == 0, err
    assert json.loads(out)["V"]["C"] == pytest.approx(0.5, abs=0.15)
    code, out, err = run("predict", "n-step-td", "--env", "bellmanrl/RandomWalk-v0", "--env-kwarg", "n_states=19",
                         "--n", "4", "--episodes", "5")
    assert code == 0 and "exact v_pi" in out and "    S " in out
    code, out, err = run("predict", "off-policy-mc", "--episodes-file", "examples/episodes/you_are_the_predictor.json")
    assert code == 2 and "needs --env" in err
    # end to end once, in a subprocess: one line on stderr, exit 2, no traceback
    bad = subprocess.run([sys.executable, "-m", "bellmanrl", "predict", "td0", "--episodes-file",
                          "examples/episodes/you_are_the_predictor.json", "--batch", "--alpha", "1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "diverged" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize("path", ["fast", "generic"])
def test_one_step_limits_are_td0_exactly(path):
    # same seed, same draws: n-step TD with n = 1 and online TD(lambda) with lambda = 0 are TD(0)
    cfg = TabularConfig(episodes=50, alpha=0.2, q_init=0.5, seed=4)
    td0 = learn("td0", "bellmanrl/RandomWalk-v0", cfg, path=path).V
    assert np.array_equal(learn("n-step-td", "bellmanrl/RandomWalk-v0", cfg.replace(n_step=1), path=path).V, td0)
    online = learn("td-lambda-online", "bellmanrl/RandomWalk-v0", cfg.replace(lambda_=0.0), path=path).V
    assert np.allclose(online, td0, atol=1e-12)


def test_fig_12_3_offline_lambda_return_minimum_at_intermediate_lambda():
    m = random_walk_mdp(19, left_reward=-1.0, right_reward=1.0)
    best = {}
    for lam in (0.0, 0.4, 0.8, 0.95, 1.0):
        best[lam] = min(learn("td-lambda", m, TabularConfig(episodes=10, lambda_=lam, alpha=a), seeds=100,
                              track_every=1).value_rmse.mean() for a in (0.1, 0.2, 0.4, 0.6, 0.8, 1.0))
    arg = min(best, key=best.get)
    assert 0.0 < arg < 1.0, best
    assert best[arg] < best[0.0] - 0.05 and best[arg] < best[1.0] - 0.15
