"""Bad-input battery, command line: every malformed input is one line ``bellmanrl: error: ...``.

Each case below is something a new user can type or save; the harness
(``robustness_harness.py``) runs it in-process and asserts exit status 2, exactly one error
line, no traceback, no input file changed and bounded peak memory.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from robustness_harness import Case, check_case

MACHINE = """gamma = 0.9
states = ["ok", "worn", "broken"]
actions = ["run", "repair"]
initial = "ok"
transitions = [
  ["ok", "run", "ok", 0.8, 10.0], ["ok", "run", "worn", 0.2, 10.0], ["ok", "repair", "ok", 1.0, -2.0],
  ["worn", "run", "worn", 0.6, 6.0], ["worn", "run", "broken", 0.4, 6.0], ["worn", "repair", "ok", 1.0, -4.0],
  ["broken", "run", "broken", 1.0, 0.0], ["broken", "repair", "ok", 1.0, -20.0],
]
"""
MACHINE_JSON = json.dumps({
    "gamma": 0.9, "states": 2, "actions": 1,
    "transitions": [[0, 0, 1, 1.0, 1.0], [1, 0, 0, 1.0, 0.0]],
})


def model_json(**changes) -> str:
    """The two-state JSON model with some keys replaced (``None`` deletes the key)."""
    table = json.loads(MACHINE_JSON)
    for k, v in changes.items():
        if v is None:
            table.pop(k, None)
        else:
            table[k] = v
    return json.dumps(table)


def raw_model(text: str) -> str:
    """A JSON model whose ``transitions`` (or another value) is spliced in as raw text."""
    return text


def npz(**members):
    """A writer of an ``.npz`` model: the two-state model's arrays with ``members`` replaced."""
    base = dict(
        n_states=np.array(2), n_actions=np.array(1), indptr=np.array([0, 1, 2]), indices=np.array([1, 0], dtype=np.int32),
        data=np.array([1.0, 1.0]), reward=np.array([1.0, 0.0]), gamma=np.array(0.9),
    )
    for k, v in members.items():
        if v is None:
            base.pop(k)
        else:
            base[k] = v

    def write(path):
        with open(path, "wb") as fh:
            np.savez(fh, **base)

    return write


CHAIN = json.dumps({"states": ["a", "b"], "P": [[0.5, 0.5], [0.2, 0.8]]})

# ----------------------------------------------------------------- solve: model files
MODEL_TEXTS = {
    "empty": "",
    "not-json": "{gamma: 0.9",
    "top-list": "[1, 2, 3]",
    "top-number": "7",
    "binary": b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe",
    "latin1": "{\"gamma\": 0.9, \"name\": \"caf\xe9\"}".encode("latin-1"),
    "utf16": MACHINE_JSON.encode("utf-16"),
    "nested": "[" * 100000 + "]" * 100000,
    "nested-obj": '{"a":' * 50000 + "1" + "}" * 50000,
    "big-int-digits": '{"gamma": 0.9, "states": ' + "9" * 5000 + ', "actions": 1, "transitions": [[0,0,0,1]]}',
    "huge-states": model_json(states=1_000_000_000),
    "huge-actions": model_json(actions=10**12),
    "huge-both": model_json(states=100000, actions=100000),
    "states-negative": model_json(states=-3),
    "states-zero": model_json(states=0),
    "states-float": model_json(states=2.5),
    "states-true": model_json(states=True),
    "states-string": model_json(states="two"),
    "states-dict": model_json(states={"a": 1}),
    "states-dup": model_json(states=["a", "a"]),
    "states-empty": model_json(states=[]),
    "actions-missing": model_json(actions=None),
    "gamma-missing": model_json(gamma=None),
    "gamma-string": model_json(gamma="0.9"),
    "gamma-true": model_json(gamma=True),
    "gamma-list": model_json(gamma=[0.9]),
    "gamma-big": model_json(gamma=1.5),
    "gamma-negative": model_json(gamma=-0.1),
    "gamma-huge-int": '{"gamma": 1' + "0" * 400 + ', "states": 2, "actions": 1, "transitions": [[0,0,1,1],[1,0,0,1]]}',
    "gamma-nan": '{"gamma": NaN, "states": 2, "actions": 1, "transitions": [[0,0,1,1],[1,0,0,1]]}',
    "gamma-inf": '{"gamma": Infinity, "states": 2, "actions": 1, "transitions": [[0,0,1,1],[1,0,0,1]]}',
    "prob-10e400": '{"gamma": 0.9, "states": 2, "actions": 1, "transitions": [[0,0,1,1' + "0" * 400 + '],[1,0,0,1]]}',
    "prob-1e400": '{"gamma": 0.9, "states": 2, "actions": 1, "transitions": [[0,0,1,1e400],[1,0,0,1]]}',
    "reward-10e400": '{"gamma": 0.9, "states": 2, "actions": 1, "transitions": [[0,0,1,1,1' + "0" * 400 + '],[1,0,0,1]]}',
    "reward-nan": '{"gamma": 0.9, "states": 2, "actions": 1, "transitions": [[0,0,1,1,NaN],[1,0,0,1]]}',
    "prob-negative": model_json(transitions=[[0, 0, 1, -0.5], [0, 0, 0, 1.5], [1, 0, 0, 1]]),
    "prob-half": model_json(transitions=[[0, 0, 1, 0.5], [1, 0, 0, 1]]),
    "prob-string": model_json(transitions=[[0, 0, 1, "1"], [1, 0, 0, 1]]),
    "prob-true": model_json(transitions=[[0, 0, 1, True], [1, 0, 0, 1]]),
    "prob-null": model_json(transitions=[[0, 0, 1, None], [1, 0, 0, 1]]),
    "prob-list": model_json(transitions=[[0, 0, 1, [1]], [1, 0, 0, 1]]),
    "reward-string": model_json(transitions=[[0, 0, 1, 1, "x"], [1, 0, 0, 1]]),
    "row-short": model_json(transitions=[[0, 0, 1], [1, 0, 0, 1]]),
    "row-long": model_json(transitions=[[0, 0, 1, 1, 0, 0], [1, 0, 0, 1]]),
    "row-dict": model_json(transitions=[{"s": 0}, [1, 0, 0, 1]]),
    "row-string": model_json(transitions=["0 0 1 1", [1, 0, 0, 1]]),
    "state-out-of-range": model_json(transitions=[[0, 0, 5, 1], [1, 0, 0, 1]]),
    "state-negative": model_json(transitions=[[0, 0, -1, 1], [1, 0, 0, 1]]),
    "state-float": model_json(transitions=[[0, 0, 0.5, 1], [1, 0, 0, 1]]),
    "state-huge": model_json(transitions=[[0, 0, 10**30, 1], [1, 0, 0, 1]]),
    "state-unknown-label": model_json(transitions=[[0, 0, "zz", 1], [1, 0, 0, 1]]),
    "action-out-of-range": model_json(transitions=[[0, 3, 1, 1], [1, 0, 0, 1]]),
    "row-repeated": model_json(transitions=[[0, 0, 1, 0.5], [0, 0, 1, 0.5], [1, 0, 0, 1]]),
    "row-missing": model_json(transitions=[[0, 0, 1, 1]]),
    "transitions-empty": model_json(transitions=[]),
    "transitions-dict": model_json(transitions={"a": 1}),
    "transitions-missing": model_json(transitions=None),
    "terminal-float": model_json(terminal=[0.7]),
    "terminal-out": model_json(terminal=[9]),
    "terminal-bool": model_json(terminal=[True]),
    "terminal-dict": model_json(terminal={"a": 1}),
    "terminal-reward": model_json(terminal=[1], transitions=[[0, 0, 1, 1], [1, 0, 0, 1, 5.0]]),
    "terminal-values-bad": model_json(terminal=[1], transitions=[[0, 0, 1, 1, 1.0]], terminal_values={"0": 1.0}),
    "terminal-values-string": model_json(terminal=[1], transitions=[[0, 0, 1, 1, 1.0]], terminal_values="x"),
    "initial-unknown": model_json(initial="zz"),
    "initial-sum": model_json(initial={"0": 0.3}),
    "initial-negative": model_json(initial={"0": -1, "1": 2}),
    "initial-float-index": model_json(initial=[0.3, 0.3]),
    "initial-huge": model_json(initial={"0": 1e400}),
    "format-wrong": model_json(format="other-1"),
    "format-list": model_json(format=[1]),
    "name-list": model_json(name=["x"]),
}
MODEL_CASES = []
for key, text in MODEL_TEXTS.items():
    MODEL_CASES.append(Case(f"solve-json-{key}", ("solve", "{d}/m.json"), {"m.json": text}))
TOML_TEXTS = {
    "binary": b"\xff\xfe\x00garbage\x80\x81",
    "bad-syntax": "gamma = = 0.9",
    "huge-states": 'gamma = 0.9\nstates = 1000000000\nactions = 2\ntransitions = [[0, 0, 0, 1.0]]\n',
    "gamma-string": MACHINE.replace("gamma = 0.9", 'gamma = "0.9"'),
    "gamma-true": MACHINE.replace("gamma = 0.9", "gamma = true"),
    "gamma-date": MACHINE.replace("gamma = 0.9", "gamma = 1979-05-27"),
    "prob-date": MACHINE.replace('["ok", "repair", "ok", 1.0, -2.0]', '["ok", "repair", "ok", 1979-05-27, -2.0]'),
    "big-int": MACHINE.replace("gamma = 0.9", "gamma = 0.9\nstates = 99999999999999999999"),
    "terminal-float": MACHINE.replace("initial", "terminal = [0.7]\ninitial"),
    "nan-prob": MACHINE.replace("0.8, 10.0", "nan, 10.0"),
    "inf-reward": MACHINE.replace("0.8, 10.0", "0.8, inf"),
    "deep-array": "gamma = 0.9\nx = " + "[" * 5000 + "]" * 5000 + "\n",
}
for key, text in TOML_TEXTS.items():
    MODEL_CASES.append(Case(f"solve-toml-{key}", ("solve", "{d}/m.toml"), {"m.toml": text}))
NPZ_VARIANTS = {
    "index-negative": npz(indices=np.array([-5, 0], dtype=np.int32)),
    "index-out-of-range": npz(indices=np.array([1, 99999], dtype=np.int32)),
    "index-int64-huge": npz(indices=np.array([2**40, 0])),
    "indptr-decreasing": npz(indptr=np.array([0, 2, 1])),
    "indptr-past-end": npz(indptr=np.array([0, 1, 7])),
    "indptr-not-zero": npz(indptr=np.array([1, 1, 2])),
    "indptr-negative": npz(indptr=np.array([0, -1, 2])),
    "indptr-float": npz(indptr=np.array([0.0, 1.5, 2.0])),
    "indptr-2d": npz(indptr=np.array([[0, 1, 2]])),
    "indices-float": npz(indices=np.array([1.5, 0.0])),
    "indices-string": npz(indices=np.array(["1", "0"])),
    "data-string": npz(data=np.array(["a", "b"])),
    "data-bool": npz(data=np.array([True, True])),
    "data-complex": npz(data=np.array([1 + 1j, 1.0])),
    "data-2d": npz(data=np.array([[1.0, 1.0]])),
    "data-short": npz(data=np.array([1.0])),
    "reward-string": npz(reward=np.array(["x", "y"])),
    "reward-nan": npz(reward=np.array([np.nan, 0.0])),
    "n-states-huge": npz(n_states=np.array(10**15)),
    "n-states-negative": npz(n_states=np.array(-2)),
    "n-states-zero": npz(n_states=np.array(0)),
    "n-states-float": npz(n_states=np.array(2.5)),
    "n-states-string": npz(n_states=np.array("two")),
    "n-states-vector": npz(n_states=np.array([2, 2])),
    "n-actions-zero": npz(n_actions=np.array(0)),
    "gamma-string": npz(gamma=np.array("0.9")),
    "gamma-vector": npz(gamma=np.array([0.9, 0.9])),
    "gamma-big": npz(gamma=np.array(3.0)),
    "terminal-float": npz(terminal=np.array([0.7])),
    "terminal-string": npz(terminal=np.array(["x"])),
    "initial-string": npz(initial=np.array(["x", "y"])),
    "initial-short": npz(initial=np.array([1.0])),
    "labels-2d": npz(state_labels=np.array([["a", "b"]])),
    "labels-count": npz(state_labels=np.array(["a"])),
    "missing-data": npz(data=None),
    "missing-gamma": npz(gamma=None),
}
for key, writer in NPZ_VARIANTS.items():
    MODEL_CASES.append(Case(f"solve-npz-{key}", ("solve", "{d}/m.npz"), {"m.npz": writer}))
MODEL_CASES += [
    Case("solve-npz-not-zip", ("solve", "{d}/m.npz"), {"m.npz": b"PK\x03\x04 not really"}),
    Case("solve-npz-text", ("solve", "{d}/m.npz"), {"m.npz": "hello"}),
    Case("solve-npz-empty", ("solve", "{d}/m.npz"), {"m.npz": b""}),
    Case("solve-npz-pickle", ("solve", "{d}/m.npz"),
         {"m.npz": lambda p: np.savez(open(p, "wb"), n_states=np.array([{"a": 1}], dtype=object))}),
    Case("solve-missing-file", ("solve", "{d}/nope.json")),
    Case("solve-folder", ("solve", "{d}")),
    Case("solve-unknown-suffix", ("solve", "{d}/m.xyz"), {"m.xyz": "hello"}),
    Case("solve-unknown-env", ("solve", "NoSuchEnv-v0")),
]
# ----------------------------------------------------------------- solve: options
OK = {"m.toml": MACHINE}
SOLVE_OPTIONS = [
    ("gamma-2", ["--gamma", "2"]), ("gamma-nan", ["--gamma", "nan"]), ("gamma-neg", ["--gamma", "-1"]),
    ("gamma-text", ["--gamma", "abc"]), ("theta-neg", ["--theta", "-1"]), ("theta-nan", ["--theta", "nan"]),
    ("theta-zero", ["--theta", "0"]), ("max-iter-neg", ["--max-iter", "-5"]), ("max-iter-zero", ["--max-iter", "0"]),
    ("m-neg", ["--algo", "modified-policy-iteration", "--m", "-1"]), ("horizon-neg", ["--algo", "finite-horizon", "--horizon", "-1"]),
    ("horizon-huge", ["--algo", "finite-horizon", "--horizon", "10000000000"]),
    ("method-unknown", ["--method", "magic"]), ("show-k-text", ["--show-k", "a,b"]), ("show-k-neg", ["--show-k", "-1"]),
    ("terminal-reward-text", ["--algo", "finite-horizon", "--horizon", "3", "--terminal-reward", "x,y"]),
    ("terminal-reward-count", ["--algo", "finite-horizon", "--horizon", "3", "--terminal-reward", "1,2"]),
    ("tau-zero", ["--algo", "relative-value-iteration", "--tau", "0"]), ("tau-two", ["--algo", "relative-value-iteration", "--tau", "2"]),
    ("from-samples-zero", ["--from-samples", "0"]), ("from-samples-neg", ["--from-samples", "-3"]),
    ("from-samples-huge", ["--from-samples", "10000000000000"]),
    ("seed-neg", ["--from-samples", "5", "--seed", "-1"]), ("seed-huge", ["--from-samples", "5", "--seed", str(2**70)]),
    ("policy-missing", ["--algo", "evaluate", "--policy", "{d}/nope.json"]),
    ("plot-suffix", ["--plot", "{d}/out.xyz"]), ("plot-folder", ["--plot", "{d}"]),
    ("plot-unwritable", ["--plot", "/proc/nope/out.png"]),
    ("episodes-missing", ["--from-episodes", "{d}/nope.json"]),
]
SOLVE_CASES = [Case(f"solve-opt-{k}", ("solve", "{d}/m.toml", *argv), OK) for k, argv in SOLVE_OPTIONS]
POLICY_FILES = {
    "ragged": "[[0.5, 0.5], [1.0]]",
    "ragged-deep": "[[0.5, [0.5]], [1.0, 0.0], [1, 0]]",
    "wrong-length": "[0, 1]",
    "unknown-action": '["run", "fly", "run"]',
    "negative": "[-1, 0, 0]",
    "float": "[0.5, 0, 0]",
    "huge": "[" + "9" * 5000 + ", 0, 0]",
    "binary": b"\xff\xd8\xff\xe0\x00\x10JFIF",
    "nested": "[" * 100000 + "]" * 100000,
    "dict-no-policy": '{"pi": [0, 0, 0]}',
    "probs-bad-sum": "[[0.5, 0.4], [1, 0], [1, 0]]",
    "probs-negative": "[[1.5, -0.5], [1, 0], [1, 0]]",
    "probs-string": '[["a", "b"], [1, 0], [1, 0]]',
    "null": "null",
    "number": "3",
    "bools": "[true, false, true]",
}
for key, text in POLICY_FILES.items():
    SOLVE_CASES.append(Case(f"solve-policy-{key}", ("solve", "{d}/m.toml", "--algo", "evaluate", "--policy", "{d}/p.json"),
                            {**OK, "p.json": text}))
SOLVE_CASES += [
    Case("solve-policy-text-binary", ("solve", "{d}/m.toml", "--algo", "evaluate", "--policy", "{d}/p.txt"), {**OK, "p.txt": b"\xff\xfe\x80"}),
    Case("solve-policy-text-bad", ("solve", "{d}/m.toml", "--algo", "evaluate", "--policy", "{d}/p.txt"), {**OK, "p.txt": "QQQ"}),
    Case("solve-policy-letters-short", ("solve", "{d}/m.toml", "--algo", "evaluate", "--policy", "RR"), OK),
]
EPISODE_FILES = {
    "binary": b"\x00\x01\x02\xff",
    "not-json": "[[0, 1",
    "nested": "[" * 100000 + "]" * 100000,
    "dict": '{"a": 1}',
    "ragged": "[[[0, 0, 1.0, 1]], [[0]]]",
    "strings": '[[["a", "b", "c", "d"]]]',
    "unknown-state": "[[[9, 0, 1.0, 1]]]",
    "negative-action": "[[[0, -1, 1.0, 1]]]",
    "huge-int": "[[[" + "9" * 5000 + ", 0, 1.0, 1]]]",
    "nan-reward": "[[[0, 0, NaN, 1]]]",
    "empty": "[]",
}
for key, text in EPISODE_FILES.items():
    SOLVE_CASES.append(Case(f"solve-episodes-{key}", ("solve", "{d}/m.toml", "--from-episodes", "{d}/e.json"), {**OK, "e.json": text}))

# ----------------------------------------------------------------- chain
CHAIN_TEXTS = {
    "binary": b"\xff\xfe\xfd",
    "nested": "[" * 100000 + "]" * 100000,
    "P-missing": '{"states": ["a"]}',
    "P-ragged": '{"P": [[1.0], [0.5, 0.5]]}',
    "P-string": '{"P": [["a", "b"], [1, 0]]}',
    "P-sum": '{"P": [[0.5, 0.4], [1, 0]]}',
    "P-negative": '{"P": [[1.5, -0.5], [1, 0]]}',
    "P-1e400": '{"P": [[1e400, 0], [1, 0]]}',
    "P-10e400": '{"P": [[1' + "0" * 400 + ', 0], [1, 0]]}',
    "P-huge-digits": '{"P": [[' + "9" * 5000 + ', 0], [1, 0]]}',
    "P-empty": '{"P": []}',
    "P-number": '{"P": 3}',
    "P-nan": '{"P": [[NaN, 1], [1, 0]]}',
    "states-count-mismatch": '{"states": ["a", "b", "c"], "P": [[0.5, 0.5], [0.2, 0.8]]}',
    "states-dup": '{"states": ["a", "a"], "P": [[0.5, 0.5], [0.2, 0.8]]}',
    "top-list": "[[1]]",
}
CHAIN_CASES = [Case(f"chain-file-{k}", ("chain", "{d}/c.json"), {"c.json": t}) for k, t in CHAIN_TEXTS.items()]
CHAIN_OPTIONS = [
    ("steps-neg", ["--steps", "-1"]), ("steps-text", ["--steps", "x"]),
    ("sample-neg", ["--sample", "-1"]), ("sample-huge", ["--sample", "10000000000"]),
    ("seed-neg", ["--sample", "3", "--seed", "-1"]), ("seed-huge", ["--sample", "3", "--seed", str(2**70)]),
    ("initial-sum", ["--initial", "0.5,0.2"]), ("initial-count", ["--initial", "0.5,0.2,0.3"]),
    ("initial-unknown", ["--initial", "zz"]), ("initial-negative", ["--initial", "-0.5,1.5"]), ("initial-nan", ["--initial", "nan,nan"]),
    ("initial-index-out", ["--initial", "7"]), ("method-unknown", ["--method", "x"]),
]
CHAIN_CASES += [Case(f"chain-opt-{k}", ("chain", "{d}/c.json", *argv), {"c.json": CHAIN}) for k, argv in CHAIN_OPTIONS]
CHAIN_CASES += [Case("chain-unknown", ("chain", "NoChain"))]


@pytest.mark.parametrize("case", MODEL_CASES + SOLVE_CASES + CHAIN_CASES, ids=str)
def test_bad_input_is_one_line(case, tmp_path):
    check_case(case, tmp_path)


# ----------------------------------------------------------------- learn, predict, tune, compare, maintenance
LEARN = ("learn", "q-learning", "{d}/m.toml")
LEARN_OPTIONS = [
    ("episodes-zero", ["--episodes", "0"]), ("episodes-negative", ["--episodes", "-5"]),
    ("episodes-float", ["--episodes", "1e12"]), ("episodes-huge", ["--episodes", "1000000000000"]),
    ("seeds-zero", ["--seeds", "0"]), ("seeds-huge", ["--seeds", "100000000000", "--episodes", "10"]),
    ("alpha-zero", ["--alpha", "0"]), ("alpha-two", ["--alpha", "2"]), ("alpha-nan", ["--alpha", "nan"]),
    ("gamma-two", ["--gamma", "2"]), ("epsilon-two", ["--epsilon", "2"]), ("epsilon-negative", ["--epsilon", "-0.1"]),
    ("max-steps-negative", ["--max-steps", "-1"]), ("n-step-zero", ["--algo-placeholder"]),
    ("seed-negative", ["--seed", "-1"]), ("seed-huge", ["--seed", str(2**70)]),
    ("track-every-negative", ["--track-every", "-1"]), ("temperature-zero", ["--exploration", "boltzmann", "--temperature", "0"]),
    ("plot-folder", ["--episodes", "10", "--plot", "{d}"]), ("plot-suffix", ["--episodes", "10", "--plot", "{d}/x.xyz"]),
    ("plot-unwritable", ["--episodes", "10", "--plot", "/proc/nowhere/x.png"]),
    ("policy-for-control", ["--policy", "RRR"]), ("env-kwarg-unknown", ["--env-kwarg", "size=3"]),
]
CLI_CASES = [Case(f"learn-{k}", (*LEARN, *argv), OK) for k, argv in LEARN_OPTIONS if argv != ["--algo-placeholder"]]
CLI_CASES += [
    Case("learn-n-step-zero", ("learn", "n-step-sarsa", "{d}/m.toml", "--n-step", "0"), OK),
    Case("learn-lambda-two", ("learn", "sarsa-lambda", "{d}/m.toml", "--lambda", "2"), OK),
    Case("learn-unknown-algo", ("learn", "no-such", "{d}/m.toml"), OK),
    Case("learn-unknown-env", ("learn", "q-learning", "NoSuchEnv-v0")),
    Case("learn-binary-model", ("learn", "q-learning", "{d}/m.json"), {"m.json": b"\x00\xff\xfe"}),
    Case("learn-frozenlake-kwarg-type", ("learn", "q-learning", "bellmanrl/FrozenLake-v0", "--env-kwarg", "success_rate=abc")),
    Case("learn-frozenlake-kwarg-size", ("learn", "q-learning", "bellmanrl/FrozenLake-v0", "--env-kwarg", "size=abc")),
    Case("learn-frozenlake-kwarg-desc", ("learn", "q-learning", "bellmanrl/FrozenLake-v0", "--env-kwarg", "desc=5")),
    Case("learn-kwarg-no-equals", ("learn", "q-learning", "bellmanrl/FrozenLake-v0", "--env-kwarg", "size")),
    Case("learn-prediction-policy-bad", ("learn", "td0", "{d}/m.toml", "--policy", "{d}/p.json"),
         {**OK, "p.json": "[[0.5], [1]]"}),
]
for key, text in EPISODE_FILES.items():
    CLI_CASES.append(Case(f"predict-episodes-{key}", ("predict", "td0", "--episodes-file", "{d}/e.json"), {"e.json": text}))
CLI_CASES += [
    Case("predict-missing", ("predict", "td0", "--episodes-file", "{d}/nope.json")),
    Case("predict-gamma-two", ("predict", "td0", "--episodes-file", "{d}/e.json", "--gamma", "2"),
         {"e.json": "[[[0, 0, 1.0]]]"}),
    Case("predict-sweeps-zero", ("predict", "td0", "--episodes-file", "{d}/e.json", "--sweeps", "0"),
         {"e.json": "[[[0, 0, 1.0]]]"}),
]
OBJ = ("q-learning", "FrozenLake-v1", "--episodes", "5", "--quiet")
CLI_CASES += [
    Case("tune-run-dir-file", ("tune", *OBJ, "--trials", "1", "--run-dir", "{d}/f"), {"f": "x"}),
    Case("tune-run-dir-under-file", ("tune", *OBJ, "--trials", "1", "--run-dir", "{d}/f/x"), {"f": "x"}),
    Case("tune-every-trial-fails", ("tune", *OBJ, "--trials", "2", "--param", "nosuch=3", "--run-dir", "{d}/t")),
    Case("tune-bad-param-value", ("tune", *OBJ, "--trials", "2", "--param", "alpha=7", "--run-dir", "{d}/t")),
    Case("tune-trials-negative", ("tune", *OBJ, "--trials", "-1", "--run-dir", "{d}/t")),
    Case("tune-seeds-zero", ("tune", *OBJ, "--trials", "1", "--seeds", "0", "--run-dir", "{d}/t")),
    Case("tune-seed-negative", ("tune", *OBJ, "--trials", "1", "--seed", "-1", "--run-dir", "{d}/t")),
    Case("tune-space-binary", ("tune", *OBJ, "--trials", "1", "--space", "{d}/s.toml", "--run-dir", "{d}/t"),
         {"s.toml": b"\xff\xfe\x00"}),
    Case("tune-space-bad", ("tune", *OBJ, "--trials", "1", "--space", "{d}/s.toml", "--run-dir", "{d}/t"),
         {"s.toml": "[alpha]\nlow = 'x'\n"}),
    Case("tune-space-unknown-param", ("tune", *OBJ, "--trials", "1", "--space", "{d}/s.toml", "--run-dir", "{d}/t"),
         {"s.toml": "[warp]\nlow = 0.1\nhigh = 0.5\n"}),
    Case("tune-space-nested", ("tune", *OBJ, "--trials", "1", "--space", "{d}/s.toml", "--run-dir", "{d}/t"),
         {"s.toml": "x = " + "[" * 3000 + "]" * 3000}),
    Case("tune-storage-bad", ("tune", *OBJ, "--trials", "1", "--storage", "nosuchdb://x", "--run-dir", "{d}/t")),
    Case("tune-unknown-algo", ("tune", "no-such", "FrozenLake-v1", "--trials", "1", "--run-dir", "{d}/t")),
    Case("compare-run-dir-file", ("compare", *OBJ, "--seeds", "1", "--run-dir", "{d}/f"), {"f": "x"}),
    Case("compare-every-seed-fails", ("compare", *OBJ, "--seeds", "2", "--param", "alpha=7", "--run-dir", "{d}/c")),
    Case("compare-params-imports-code", ("compare", "a", "FrozenLake-v1", "--episodes", "5", "--quiet", "--params", "{d}/p.toml",
                                         "--run-dir", "{d}/c"), {"p.toml": '[a]\nalgo = "os:system"\n'}),
    Case("compare-params-algo-number", ("compare", "a", "FrozenLake-v1", "--episodes", "5", "--quiet", "--params", "{d}/p.toml",
                                        "--run-dir", "{d}/c"), {"p.toml": "[a]\nalgo = 5\n"}),
    Case("compare-params-binary", ("compare", *OBJ, "--params", "{d}/p.toml", "--run-dir", "{d}/c"), {"p.toml": b"\xff\x00"}),
    Case("compare-params-not-table", ("compare", *OBJ, "--params", "{d}/p.toml", "--run-dir", "{d}/c"),
         {"p.toml": "q-learning = 3\n"}),
    Case("compare-duplicate", ("compare", "q-learning,q-learning", "FrozenLake-v1", "--run-dir", "{d}/c")),
    Case("compare-ci-unknown", ("compare", *OBJ, "--ci", "magic", "--run-dir", "{d}/c")),
    Case("maintenance-config-binary", ("maintenance", "solve", "--config", "{d}/m.toml"), {"m.toml": b"\xff\xfe\x00"}),
    Case("maintenance-config-nested", ("maintenance", "solve", "--config", "{d}/m.toml"),
         {"m.toml": "x = " + "[" * 3000 + "]" * 3000}),
    Case("maintenance-config-missing", ("maintenance", "solve", "--config", "{d}/nope.toml")),
    Case("maintenance-set-bad", ("maintenance", "solve", "--set", "scales=abc")),
    Case("maintenance-set-unknown", ("maintenance", "solve", "--set", "warp=1")),
    Case("train-config-binary", ("train", "dqn", "--env", "CartPole-v1", "--config", "{d}/c.toml", "--run-dir", "{d}/r"),
         {"c.toml": b"\xff\xfe\x00"}),
    Case("train-config-nested", ("train", "dqn", "--env", "CartPole-v1", "--config", "{d}/c.toml", "--run-dir", "{d}/r"),
         {"c.toml": "x = " + "[" * 3000 + "]" * 3000}),
    Case("train-buffer-huge", ("train", "dqn", "--env", "CartPole-v1", "--set", "buffer_size=1000000000000",
                               "--timesteps", "100", "--run-dir", "{d}/r", "--no-tensorboard")),
    Case("train-set-unknown", ("train", "dqn", "--env", "CartPole-v1", "--set", "warp=1", "--run-dir", "{d}/r")),
    Case("train-set-type", ("train", "dqn", "--env", "CartPole-v1", "--set", "learning_rate=fast", "--run-dir", "{d}/r")),
    Case("train-timesteps-negative", ("train", "dqn", "--env", "CartPole-v1", "--timesteps", "-1", "--run-dir", "{d}/r")),
    Case("train-seed-negative", ("train", "dqn", "--env", "CartPole-v1", "--seed", "-1", "--run-dir", "{d}/r")),
    Case("train-seed-huge", ("train", "dqn", "--env", "CartPole-v1", "--seed", str(2**70), "--run-dir", "{d}/r")),
    Case("train-checkpoint-every-negative", ("train", "dqn", "--env", "CartPole-v1", "--checkpoint-every", "-1")),
    Case("train-continuous-env", ("train", "dqn", "--env", "Pendulum-v1", "--run-dir", "{d}/r")),
    Case("train-no-algo", ("train", "--env", "CartPole-v1")),
]


@pytest.mark.parametrize("case", CLI_CASES, ids=str)
def test_command_bad_input_is_one_line(case, tmp_path):
    check_case(case, tmp_path)


# ----------------------------------------------------------------- generated command lines
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from robustness_harness import problems, run_cli  # noqa: E402

# small numbers (which run), huge ones (which must be refused before any work), and junk text
_flag_values = st.one_of(st.integers(-1000, 1000).map(str), st.sampled_from([str(2**40), str(2**70), "1e400", "-1e30"]),
                         st.floats(min_value=-1e3, max_value=1e3, allow_subnormal=False).map(repr),
                         st.text(alphabet="abc01-.,e/", max_size=8))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flag=st.sampled_from(["--steps", "--sample", "--seed", "--initial"]), value=_flag_values)
def test_generated_chain_flags_run_or_give_one_line(flag, value):
    argv = ["chain", "Weather", f"{flag}={value}"]
    if flag == "--steps":
        argv.append("--json")
    if flag == "--seed":
        argv.append("--sample=3")
    out = run_cli(argv)
    if out.status not in (0, 1):  # 1: it ran and reported an unconverged solve, a result and not an error
        assert not problems(out), f"{argv}: {out.stderr[-500:]}"


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flag=st.sampled_from(["--gamma", "--max-iter", "--from-samples", "--seed"]),
       value=_flag_values)
def test_generated_solve_flags_run_or_give_one_line(flag, value, tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(MACHINE, encoding="utf-8")
    argv = ["solve", str(path), f"{flag}={value}", "--json"]
    if flag == "--seed":
        argv.append("--from-samples=3")
    out = run_cli(argv)
    if out.status not in (0, 1):  # 1: it ran and reported an unconverged solve, a result and not an error
        assert not problems(out), f"{argv}: {out.stderr[-500:]}"
