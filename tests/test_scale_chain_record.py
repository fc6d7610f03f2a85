"""Large chains from a file (sparse rows, progress on stderr) and `record`'s memory estimate up front."""

import json

import numpy as np
import pytest
import scipy.sparse as sp

from bellmanrl.errors import ModelFileError
from bellmanrl.mdp.chain import MarkovChain
from bellmanrl.mdp.io import load_chain
from robustness_harness import problems, run_cli
import test_deep_record

run_dir = test_deep_record.run_dir  # the same small trained run (a module-scoped fixture)


def _ring(path, S: int):
    """Each state moves to the next or to the one 3 ahead, 1/2 each: doubly stochastic, so uniform is stationary."""
    rows = [[s, (s + 1) % S, 0.5] for s in range(S)] + [[s, (s + 3) % S, 0.5] for s in range(S)]
    path.write_text(json.dumps({"name": "ring", "states": S, "transitions": rows}))
    return path


def _reset(path, S: int):
    """Each state moves on (the last one back to 0) or resets to 0, 1/2 each: pi_k is proportional to 2**-k."""
    rows = [[s, s + 1, 0.5] for s in range(S - 1)] + [[s, 0, 0.5] for s in range(S - 1)] + [[S - 1, 0, 1.0]]
    path.write_text(json.dumps({"name": "reset", "states": S, "transitions": rows}))
    return path


def test_a_sparse_chain_file_gives_the_dense_chain_results(tmp_path):
    S = 7
    chain = load_chain(_ring(tmp_path / "ring.json", S))
    assert chain.is_sparse and chain.n_states == S and chain.name == "ring"
    dense = np.zeros((S, S))
    for s in range(S):
        dense[s, (s + 1) % S] += 0.5
        dense[s, (s + 3) % S] += 0.5
    ref = MarkovChain(dense)
    pi0 = np.eye(S)[0]
    np.testing.assert_allclose(chain.distribution(pi0, 25), pi0 @ np.linalg.matrix_power(dense, 25), atol=1e-14)
    np.testing.assert_allclose(chain.distribution(pi0, 25), ref.distribution(pi0, 25), atol=1e-14)
    np.testing.assert_allclose(chain.stationary().distribution, np.full(S, 1 / S), atol=1e-12)
    labelled = tmp_path / "labels.json"
    labelled.write_text(json.dumps({"states": ["sun", "rain"],
                                    "transitions": [["sun", "sun", 0.9], ["sun", "rain", 0.1], ["rain", "sun", 0.5],
                                                    ["rain", "rain", 0.5]]}))
    weather = load_chain(labelled)
    np.testing.assert_allclose(weather.stationary().distribution, [5 / 6, 1 / 6], atol=1e-12)


@pytest.mark.parametrize("rows, message", [
    ([[0, 1, 1.0], [1, 0, 1.0], [0, 1, 0.0]], r"row 3: \(0 -> 1\) repeats row 1"),
    ([[0, 1, 1.0], [1, 5, 1.0]], "row 2: state index 5 is out of range 0..1"),
    ([[0, 1, 1.0], [1, 0]], r"row 2: expected \[s, s', p\]"),
    ([[0, 1, "half"], [1, 0, 1.0]], "row 1: probability must be a number"),
    ([[0, 1, 0.5], [1, 0, 1.0]], "sum"),
])
def test_sparse_chain_file_errors_name_the_row(rows, message, tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"states": 2, "transitions": rows}))
    with pytest.raises(ModelFileError, match=message):
        load_chain(path)
    out = run_cli(["chain", str(path), "--steps", "3"])  # the command: one line, exit status 2
    assert not problems(out), out.stderr
    assert out.stderr.startswith(f"bellmanrl: error: {path}")
    both = tmp_path / "both.json"
    both.write_text(json.dumps({"states": 2, "P": [[0, 1], [1, 0]], "transitions": rows}))
    with pytest.raises(ModelFileError, match="not both"):
        load_chain(both)


def test_chain_on_a_large_chain_prints_progress(tmp_path, monkeypatch):
    path = _reset(tmp_path / "big.json", 3000)
    monkeypatch.setenv("BELLMANRL_PROGRESS_INTERVAL", "0")  # a line at every update
    out = run_cli(["chain", str(path), "--steps", "50", "--stationary", "--method", "iterative", "--json"])
    assert out.status == 0, out.stderr
    lines = out.stderr.splitlines()
    assert any("phase distribution" in x and "50 steps" in x for x in lines)
    assert any("phase stationary" in x and "residual" in x for x in lines)
    assert lines[-1].startswith(f"chain {path}:") and lines[-1].endswith("done")
    result = json.loads(out.stdout)
    np.testing.assert_allclose(result["stationary"], 0.5 ** np.arange(3000) / (2 - 0.5**2999), atol=1e-10)
    quiet = run_cli(["chain", str(path), "--steps", "50", "--quiet", "--json"])
    assert quiet.status == 0 and quiet.stderr == ""


def test_chain_distribution_and_iterative_solve_report_their_steps():
    S = 50
    rows, cols = np.arange(S), (np.arange(S) + 1) % S
    P = sp.csr_matrix((np.full(S, 0.5), (rows, cols)), shape=(S, S)) + sp.eye(S, format="csr") * 0.5
    chain = MarkovChain(P)
    seen, residuals = [], []
    chain.distribution(np.eye(S)[0], 30, callback=seen.append)
    assert seen == list(range(1, 31))
    chain.stationary(method="iterative", callback=lambda k, r: residuals.append((k, r)))
    assert residuals[0][0] == 1 and all(b[0] - a[0] == 10 or a[0] == 1 for a, b in zip(residuals, residuals[1:]))
    assert residuals[-1][1] < 1e-12


def test_record_estimates_the_memory_of_its_frames_before_the_episode(run_dir, tmp_path):
    out_file = tmp_path / "long.gif"
    # CartPole frames are 600x400 RGB (720,000 bytes): 10**9 steps could never be held.
    out = run_cli(["record", str(run_dir), "--out", str(out_file), "--max-steps", str(10**9)])
    assert not problems(out), out.stderr
    assert "record --max-steps 1000000000 (up to 1000000001 frames of 600x400 pixels" in out.stderr
    from bellmanrl.resources import format_bytes

    assert f"needs about {format_bytes(2 * 600 * 400 * 3 * (10**9 + 1))} of memory" in out.stderr
    assert not out_file.exists()
    assert out.peak < 50 * 2**20  # refused from the first frame's size, not after rendering
