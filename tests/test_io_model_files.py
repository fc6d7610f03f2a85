"""Model, chain and policy files: round trips, the example file, errors that name the row."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bellmanrl.cli.main import main
from bellmanrl.envs import make_chain, make_mdp
from bellmanrl.errors import ModelFileError
from bellmanrl.mdp import TabularMDP
from bellmanrl.mdp.io import load_chain, load_model, load_policy, save_model

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "models" / "machine.toml"
BELLMANRL = [sys.executable, "-m", "bellmanrl.cli.main"]

HEADER = {"gamma": 0.9, "states": ["a", "b"], "actions": ["stay", "go"]}
GOOD_ROWS = [["a", "stay", "a", 1.0, 0.0], ["a", "go", "b", 0.7, 1.0], ["a", "go", "a", 0.3, 0.0],
             ["b", "stay", "b", 1.0, 2.0], ["b", "go", "a", 1.0, 0.0]]


def write(tmp_path, rows, name="m.json", **extra):
    path = tmp_path / name
    path.write_text(json.dumps({**HEADER, **extra, "transitions": rows}))
    return path


def same(a, b):
    np.testing.assert_array_equal(a.P_dense(), b.P_dense())
    np.testing.assert_array_equal(a.R_dense(), b.R_dense())
    np.testing.assert_array_equal(a.terminal, b.terminal)
    np.testing.assert_array_equal(a.initial, b.initial)
    assert a.gamma == b.gamma and a.state_labels == b.state_labels and a.action_labels == b.action_labels


@pytest.mark.parametrize("suffix", [".json", ".toml", ".npz"])
@pytest.mark.parametrize("env_id", ["bellmanrl/FrozenLake-v0", "bellmanrl/RussellNorvig4x3-v0"])
def test_round_trip(tmp_path, suffix, env_id):
    m = make_mdp(env_id, gamma=0.95)
    back = load_model(save_model(m, tmp_path / f"model{suffix}"))
    same(m, back)
    np.testing.assert_array_equal(m.r_sa, back.r_sa)


def test_example_file_loads_with_hand_numbers():
    m = load_model(EXAMPLE)
    assert m.state_labels == ("ok", "worn", "broken") and m.action_labels == ("run", "repair")
    assert m.gamma == 0.9 and m.initial.tolist() == [1.0, 0.0, 0.0]
    np.testing.assert_allclose(m.r_sa, [[10, -2], [6, -4], [0, -20]])
    assert m.P_dense()[1, 0, 2] == 0.4
    # make_mdp reads files too, and --gamma overrides
    assert make_mdp(str(EXAMPLE), gamma=0.5).gamma == 0.5


def test_indices_labels_and_defaults(tmp_path):
    rows = [[0, 0, 0, 1.0], [0, 1, 1, 1.0]]  # 4-element rows: reward 0; state 1 terminal needs no rows
    m = load_model(write(tmp_path, rows, states=2, actions=2, terminal=[1]))
    assert m.state_labels == ("0", "1") and m.terminal.tolist() == [False, True]
    assert m.initial.tolist() == [1.0, 0.0]  # uniform over non-terminal states
    m2 = load_model(write(tmp_path, GOOD_ROWS, initial={"b": 1.0}))
    assert m2.initial.tolist() == [0.0, 1.0]
    assert load_model(write(tmp_path, GOOD_ROWS, initial=["a", "b"])).initial.tolist() == [0.5, 0.5]


@pytest.mark.parametrize(
    "bad_row, message",
    [
        (["a", "go", "b", -0.2, 1.0], r"row 2: probability -0.2 of \(a, go -> b\) is outside \[0, 1\]"),
        (["a", "go", "c", 0.7, 1.0], r"row 2: unknown state 'c'"),
        (["a", "jump", "b", 0.7, 1.0], r"row 2: unknown action 'jump'"),
        (["a", "go", 5, 0.7, 1.0], r"row 2: state index 5 is out of range 0..1"),
        (["a", "go", "b", "x", 1.0], r"row 2: probability must be a number"),
        (["a", "go", "b"], r"row 2: expected \[s, a, s', p\]"),
        (["a", "stay", "a", 1.0, 0.0], r"row 2: \(a, stay -> a\) repeats row 1"),
    ],
)
def test_errors_name_the_row(tmp_path, bad_row, message):
    rows = [GOOD_ROWS[0], bad_row] + GOOD_ROWS[2:]
    with pytest.raises(ModelFileError, match=message):
        load_model(write(tmp_path, rows))


def test_sum_error_names_the_rows_and_pair(tmp_path):
    rows = [r[:] for r in GOOD_ROWS]
    rows[2][3] = 0.2  # (a, go) now sums to 0.9
    with pytest.raises(ModelFileError, match=r"rows 2, 3 for \(s=a, a=go\): probabilities sum to 0.9, not 1"):
        load_model(write(tmp_path, rows))
    with pytest.raises(ModelFileError, match=r"no rows for \(s=b, a=go\)"):
        load_model(write(tmp_path, GOOD_ROWS[:4]))


def test_model_validation_errors_carry_the_file(tmp_path):
    with pytest.raises(ModelFileError, match=r"m.json: .*gamma"):
        load_model(write(tmp_path, GOOD_ROWS, gamma=1.5))
    with pytest.raises(ModelFileError, match=r"row 4: terminal state 'b' has outgoing reward 2.0"):
        load_model(write(tmp_path, GOOD_ROWS, terminal=["b"]))
    bad = tmp_path / "bad.toml"
    bad.write_text("gamma = \n")
    with pytest.raises(ModelFileError, match="not valid TOML"):
        load_model(bad)
    with pytest.raises(ModelFileError, match="missing key 'states'"):
        load_model(write(tmp_path, GOOD_ROWS, states=None))
    with pytest.raises(ModelFileError, match="no such file"):
        load_model(tmp_path / "nope.json")


def test_chain_file(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('name = "coin"\nstates = ["h", "t"]\nP = [[0.5, 0.5], [0.5, 0.5]]\n')
    c = make_chain(str(path))
    assert c.name == "coin" and c.stationary_distribution().tolist() == [0.5, 0.5]
    path.write_text('states = ["h", "t"]\nP = [[0.5, 0.6], [0.5, 0.5]]\n')
    with pytest.raises(ModelFileError, match=r"row 0 \(h\).*1.1"):
        load_chain(path)


def test_policy_files(tmp_path):
    m = make_mdp("bellmanrl/FrozenLake-v0")
    (tmp_path / "p.txt").write_text("LDRU\nLDRU\nLDRU\nLDRU\n")
    assert load_policy(tmp_path / "p.txt", m).tolist() == [0, 1, 2, 3] * 4
    (tmp_path / "p.json").write_text(json.dumps(["left", 1, "R", "up"] * 4))
    assert load_policy(tmp_path / "p.json", m).tolist() == [0, 1, 2, 3] * 4
    (tmp_path / "q.json").write_text(json.dumps({"policy": [[0.25] * 4] * 16}))
    assert load_policy(tmp_path / "q.json", m).shape == (16, 4)
    rn = make_mdp("bellmanrl/RussellNorvig4x3-v0")  # 12 cells, 11 states: the solid cell's '#' is skipped
    (tmp_path / "rn.txt").write_text("RRR.\nU#U.\nULLL\n")
    assert load_policy(tmp_path / "rn.txt", rn).tolist() == [2, 2, 2, 0, 3, 3, 0, 3, 0, 0, 0]
    (tmp_path / "short.json").write_text("[0, 1]")
    with pytest.raises(ModelFileError, match="2 entries, the model has 16 states"):
        load_policy(tmp_path / "short.json", m)


def run_cli(*args):
    return subprocess.run([*BELLMANRL, *args], capture_output=True, text=True, cwd=ROOT, timeout=60)


def test_cli_envs_and_chain(capsys):
    out = run_cli("envs")  # one end-to-end run of the installed entry point
    assert out.returncode == 0
    assert "bellmanrl/FrozenLake-v0" in out.stdout and "WeatherWindy" in out.stdout
    assert main(["chain", "Weather", "--initial", "1,0,0", "--steps", "2", "--stationary", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(data["distribution"], [0.32, 0.12, 0.56])
    np.testing.assert_allclose(data["stationary"], np.array([25, 15, 31]) / 71)
    assert main(["chain", "Weather", "--initial", "sunny", "--steps", "2", "--stationary"]) == 0
    text = capsys.readouterr().out
    assert "0.3200" in text and "0.3521" in text


def test_cli_chain_reports_reducible_chain(tmp_path, capsys):
    path = tmp_path / "two.json"
    path.write_text(json.dumps({"states": ["x", "y"], "P": [[1, 0], [0, 1]]}))
    assert main(["chain", str(path), "--stationary", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["unique"] is False and data["stationary"] is None and data["closed_classes"] == [["x"], ["y"]]


@pytest.mark.parametrize("args", [["chain", "Wether"], ["chain", "Weather", "--initial", "0.5,0.2"],
                                  ["chain", "nofile.toml"], ["chain", "Weather", "--steps", "-1"]])
def test_cli_errors_are_one_line(capsys, args):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("bellmanrl: error: ")


@settings(max_examples=25, deadline=None)
@given(S=st.integers(1, 6), A=st.integers(1, 3), seed=st.integers(0, 2**31 - 1),
       suffix=st.sampled_from([".json", ".toml", ".npz"]), labelled=st.booleans())
def test_round_trip_random_models(tmp_path_factory, S, A, seed, suffix, labelled):
    """Any valid model survives save/load exactly (probabilities and rewards written with repr)."""
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S), size=(S, A)) * (rng.random((S, A, S)) < 0.7)
    P[..., 0] += 1.0 - P.sum(axis=2)  # rows sum to 1 (up to rounding)
    P = np.clip(P, 0.0, None)
    P /= P.sum(axis=2, keepdims=True)
    R = np.round(rng.normal(size=(S, A, S)), 3) * (P > 0)
    labels = dict(state_labels=[f"s{i}" for i in range(S)], action_labels=[f"a {j}" for j in range(A)]) if labelled else {}
    m = TabularMDP(P, R, float(rng.uniform(0, 1)), **labels)
    back = load_model(save_model(m, tmp_path_factory.mktemp("rt") / f"m{suffix}"))
    same(m, back)
