"""Large JSON models and episodes files: streamed in bounded memory, or refused up front with an estimate.

``json.loads`` of a model file holds its bytes, its text and every row as Python lists at once:
19 times the file's size for the model below and 10 times for the episodes (measured). The
streamed reader holds a buffer and what the caller keeps (3.4 and 4.8 times), so the bounds
below fail if whole-file parsing comes back.
"""

import json
import tracemalloc

import numpy as np
import pytest

import bellmanrl.jsonstream as jsonstream
from bellmanrl.errors import ModelFileError, ResourceLimitError
from bellmanrl.mdp.io import load_model, save_model
from bellmanrl.tabular.offline import load_episodes, parse_episodes


def _random_model_file(path, S=2000, A=4, K=4, seed=0):
    """A model of S states, A actions and K successors each, written as save_model writes JSON."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(S):
        for a in range(A):
            for s2 in rng.choice(S, K, replace=False):
                rows.append(json.dumps([s, a, int(s2), 0.25, round(float(rng.normal()), 6)]))
    head = json.dumps({"format": "bellmanrl-mdp-1", "gamma": 0.9, "states": S, "actions": A, "terminal": []})[:-1]
    path.write_text(head + ', "transitions": [\n' + ",\n".join(rows) + "\n]}\n", encoding="utf-8")
    return path


def _peak(func, *args):
    tracemalloc.start()
    try:
        out = func(*args)
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_json_model_loads_in_a_few_times_its_size(tmp_path):
    path = _random_model_file(tmp_path / "big.json")
    size = path.stat().st_size  # about 0.9 MB, 32,000 rows
    mdp, peak = _peak(load_model, path)
    assert mdp.n_states == 2000 and mdp.n_actions == 4 and mdp.P_csr.nnz == 32000
    assert peak < 6 * size, f"peak {peak / 2**20:.1f} MiB for a {size / 2**20:.1f} MiB file"
    # the same model as whole-file parsing gives (rows exactly as written)
    data = json.loads(path.read_text())
    loaded = {(s, a, s2): (p, r) for s, a, s2, p, r in mdp.transitions()}
    assert loaded == {(s, a, s2): (p, r) for s, a, s2, p, r in data["transitions"]}


@pytest.mark.parametrize("chunk", [1, 2, 3, 5, 16, 4096])
def test_values_split_across_buffer_boundaries_read_the_same(chunk, tmp_path, monkeypatch):
    from bellmanrl.envs import make_mdp

    mdp = make_mdp("bellmanrl/FrozenLake-v0")
    path = save_model(mdp, tmp_path / "lake.json")
    episodes = [[["A", "right", 0], ["B", "left", 1.5e-3]], [[7, 0, -12345678901234567], ["\u00e9t\u00e9", "up", 2.5]]]
    epath = tmp_path / "episodes.json"
    epath.write_text("\ufeff" + json.dumps(episodes, indent=3), encoding="utf-8")
    text = path.read_text()  # literals cut at a boundary are read whole too
    path.write_text(text.replace('"gamma"', '"note": [true, false, null, -Infinity, "a\\"b"], "gamma"', 1))
    monkeypatch.setattr(jsonstream, "CHUNK", chunk)
    back = load_model(path)
    np.testing.assert_array_equal(back.P_csr.toarray(), mdp.P_csr.toarray())
    assert list(back.transitions()) == list(mdp.transitions())
    assert back.state_labels == mdp.state_labels and back.gamma == mdp.gamma
    assert load_episodes(epath) == parse_episodes(episodes)


def test_keys_in_any_order_and_after_the_rows(tmp_path):
    rows = [["a", "go", "b", 1.0, 1.0], ["b", "go", "a", 1.0, 0.0]]
    later = {"transitions": rows, "format": "bellmanrl-mdp-1", "actions": ["go"], "terminal": [], "gamma": 0.5}
    (tmp_path / "rows-first.json").write_text(json.dumps({"states": ["a", "b"], **later}))
    (tmp_path / "states-last.json").write_text(json.dumps({**later, "states": ["a", "b"]}))
    for name in ("rows-first.json", "states-last.json"):
        mdp = load_model(tmp_path / name)
        assert mdp.gamma == 0.5 and mdp.state_labels == ("a", "b") and mdp.P_csr.nnz == 2
    (tmp_path / "late-bad-format.json").write_text(json.dumps({"states": ["a", "b"], **later, "format": "other"}))
    with pytest.raises(ModelFileError, match="format 'other'"):
        load_model(tmp_path / "late-bad-format.json")


@pytest.mark.parametrize("text, message", [
    ('{"states": 2, "actions": 1, "gamma": 0.9, "transitions": [[0, 0, 1, 1.0], [1, 0, 0, 1.0], [0, 0, 1, 0.0]]}',
     r"row 3: \(0, 0 -> 1\) repeats row 1"),
    ('{"states": 2, "actions": 1, "gamma": 0.9, "terminal": [1], "transitions": [[0, 0, 1, 1.0], [1, 0, 1, 1.0, 3]]}',
     "row 2: terminal state '1' has outgoing reward 3.0"),
    ('{"states": 2, "actions": 1, "gamma": 0.9, "transitions": [[0, 0, 1, 0.5], [1, 0, 0, 1.0]]}',
     r"rows 1 for \(s=0, a=0\): probabilities sum to 0.5"),
    ('{"states": 2, "actions": 1, "gamma": 0.9, "transitions": [[0, 0, 1, 1.0], [1, 0, 0, 1.0]', r"line 1: expected .,. or .\]., found the end of the file"),
    ('{"states": 2, "actions": 1, "transitions": [[0, 0, 1, 1.0], [1, 0, 0, 1.0]]}', "missing key 'gamma'"),
    ('{"states": 2, "actions": 1, "gamma": 0.9, "transitions": []}', "missing or empty 'transitions'"),
    ('{"states": 2, "actions": 1, "gamma": 0.9, "transitions": [' + "[" * 50000 + "]" * 50000 + "]}", "nested too deeply"),
])
def test_streamed_model_errors_name_the_row(text, message, tmp_path):
    path = tmp_path / "m.json"
    path.write_text(text)
    with pytest.raises(ModelFileError, match=message):
        load_model(path)


def test_an_episodes_file_is_streamed_and_refused_up_front_when_too_big(tmp_path, monkeypatch):
    rng = np.random.default_rng(1)
    episodes = [[[f"state-{int(s)}", "right", round(float(r), 3)] for s, r in zip(rng.integers(0, 50, 40), rng.normal(size=40))]
                for _ in range(1500)]
    path = tmp_path / "episodes.json"
    path.write_text(json.dumps(episodes))
    size = path.stat().st_size  # about 1.6 MB, 60,000 steps
    got, peak = _peak(load_episodes, path)
    assert got == parse_episodes(episodes)
    assert peak < 7 * size, f"peak {peak / 2**20:.1f} MiB for a {size / 2**20:.1f} MiB file"
    # Refused from its size alone, before a byte is parsed, with the estimate in the message.
    monkeypatch.setenv("BELLMANRL_MEMORY_LIMIT", "4M")
    with pytest.raises(ResourceLimitError, match=r"episodes.json: reading its episodes needs about 1\d\.\d MiB"):
        _peak(load_episodes, path)


def test_every_value_is_read_whole_at_every_cut(tmp_path, monkeypatch):
    """Each kind of JSON value, cut by the buffer at every offset, decodes as json.loads does."""
    doc = {"note": [True, False, None, -1.5e-300, 12345678901234567890, "a\"b\u00e9\U0001F600", [], {}],
           "transitions": [[0, "x", 1, 0.25], [2, "y", 3, 1.0]]}
    for pad in range(12):
        text = " " * pad + json.dumps(doc)
        path = tmp_path / f"doc{pad}.json"
        path.write_text(text, encoding="utf-8")
        for chunk in range(1, 12):
            monkeypatch.setattr(jsonstream, "CHUNK", chunk)
            with jsonstream.JsonStream(path) as js:
                js.expect("{")
                assert js.key() == "note" and js.value() == doc["note"]
                js.expect(",")
                assert js.key() == "transitions" and list(js.elements()) == doc["transitions"]
                js.expect("}")
                js.end()
    literal = tmp_path / "literals.json"
    literal.write_text("[" + ", ".join(["true", "false", "null", "-Infinity", "NaN"] * 3) + "]")
    for chunk in range(1, 12):
        monkeypatch.setattr(jsonstream, "CHUNK", chunk)
        got = list(jsonstream.iter_json_array(literal))
        assert got[:3] == [True, False, None] and got[3] == float("-inf") and np.isnan(got[4]) and len(got) == 15
