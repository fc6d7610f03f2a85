"""Bad-input battery, Python API: user errors raise a ``BellmanRLError`` subclass, never a bare error.

Hand-written cases cover each kind once; Hypothesis then generates crafted sparse structures,
model tables and chains. Every generated input must either build a valid object or raise a
``BellmanRLError``: no ``IndexError``, ``ValueError`` from NumPy, ``MemoryError`` or native crash
(a segmentation fault would end the test run, so surviving it is part of the assertion).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bellmanrl.errors import BellmanRLError, DiscountError, ModelError, ResourceLimitError, ShapeError
from bellmanrl.mdp import TabularMDP
from bellmanrl.mdp.chain import MarkovChain
from bellmanrl.mdp.io import load_chain, load_model
from bellmanrl.mdp.model import MAX_ATOL, validate_csr_arrays
from bellmanrl.numba_cache import ensure_writable_cache
from bellmanrl.resources import available_memory, check_memory, format_bytes

P2 = np.array([[[0.0, 1.0]], [[1.0, 0.0]]])
R2 = np.zeros((2, 1))


def _csr(indices, indptr, data=None, shape=(2, 2)):
    """A CSR matrix assembled without SciPy's checks, as a crafted file or caller could."""
    m = sp.csr_matrix(shape)
    m.indices = np.asarray(indices, dtype=np.int32)
    m.indptr = np.asarray(indptr, dtype=np.int32)
    m.data = np.ones(len(indices)) if data is None else np.asarray(data)
    return m


def _coo_out_of_range():
    m = sp.coo_matrix((np.ones(2), (np.array([0, 1]), np.array([1, 0]))), shape=(2, 2))
    m.col[1] = 40  # changed after SciPy's constructor checked it
    return m


API_CASES = {
    "gamma-string": lambda: TabularMDP(P2, R2, "0.9"),
    "gamma-true": lambda: TabularMDP(P2, R2, True),
    "gamma-list": lambda: TabularMDP(P2, R2, [0.9]),
    "gamma-huge-int": lambda: TabularMDP(P2, R2, 10**400),
    "gamma-nan": lambda: TabularMDP(P2, R2, float("nan")),
    "terminal-fraction": lambda: TabularMDP(P2, R2, 0.9, terminal=[0.7]),
    "terminal-ragged": lambda: TabularMDP(P2, R2, 0.9, terminal=[[0], [0, 1]]),
    "terminal-string": lambda: TabularMDP(P2, R2, 0.9, terminal=["x"]),
    "terminal-huge": lambda: TabularMDP(P2, R2, 0.9, terminal=[1e30]),
    "atol-loose": lambda: TabularMDP(np.array([[[0.5, 0.0]], [[1.0, 0.0]]]), R2, 0.9, atol=0.5),
    "atol-negative": lambda: TabularMDP(P2, R2, 0.9, atol=-1),
    "atol-string": lambda: TabularMDP(P2, R2, 0.9, atol="1e-8"),
    "P-ragged": lambda: TabularMDP([[[0, 1]], [[1]]], R2, 0.9),
    "P-strings": lambda: TabularMDP(np.array([[["a", "b"]], [["c", "d"]]]), R2, 0.9),
    "P-2d": lambda: TabularMDP(np.eye(2), R2, 0.9),
    "P-empty": lambda: TabularMDP(np.zeros((0, 0, 0)), R2, 0.9),
    "csr-index-out-of-range": lambda: TabularMDP(_csr([1, 7], [0, 1, 2]), R2, 0.9),
    "csr-index-negative": lambda: TabularMDP(_csr([-1, 0], [0, 1, 2]), R2, 0.9),
    "csr-indptr-decreasing": lambda: TabularMDP(_csr([1, 0], [0, 2, 1]), R2, 0.9),
    "csr-indptr-too-far": lambda: TabularMDP(_csr([1, 0], [0, 1, 5]), R2, 0.9),
    "csr-indptr-short": lambda: TabularMDP(_csr([1, 0], [0, 2]), R2, 0.9),
    "csr-data-strings": lambda: TabularMDP(_csr([1, 0], [0, 1, 2], np.array(["a", "b"])), R2, 0.9),
    "csr-data-objects": lambda: TabularMDP(_csr([1, 0], [0, 1, 2], np.array([{}, {}], dtype=object)), R2, 0.9),
    "csr-data-short": lambda: TabularMDP(_csr([1, 0], [0, 1, 2], np.array([1.0])), R2, 0.9),
    "coo-index-out-of-range": lambda: TabularMDP(_coo_out_of_range(), R2, 0.9),
    "R-sparse-bad": lambda: TabularMDP(P2, _csr([5, 0], [0, 1, 2]), 0.9),
    "R-strings": lambda: TabularMDP(P2, np.array([["a"], ["b"]]), 0.9),
    "initial-ragged": lambda: TabularMDP(P2, R2, 0.9, initial=[[1], [0, 0]]),
    "initial-bad-sum": lambda: TabularMDP(P2, R2, 0.9, initial=[0.2, 0.2]),
    "labels-count": lambda: TabularMDP(P2, R2, 0.9, state_labels=["a"]),
    "sparse-flag": lambda: TabularMDP(P2, R2, 0.9, sparse="maybe"),
    "chain-ragged": lambda: MarkovChain([[1.0], [0.5, 0.5]]),
    "chain-huge-number": lambda: MarkovChain([[10**400, 0], [1, 0]]),
    "chain-sparse-bad-index": lambda: MarkovChain(_csr([1, 9], [0, 1, 2])),
    "chain-sparse-strings": lambda: MarkovChain(_csr([1, 0], [0, 1, 2], np.array(["a", "b"]))),
    "chain-atol": lambda: MarkovChain([[0.5, 0.0], [0.0, 1.0]], atol=0.6),
    "chain-steps-negative": lambda: MarkovChain([[0.0, 1.0], [1.0, 0.0]]).distribution(None, -1),
    "chain-steps-fraction": lambda: MarkovChain([[0.0, 1.0], [1.0, 0.0]]).distribution(None, 2.5),
    "chain-history-huge": lambda: MarkovChain([[0.0, 1.0], [1.0, 0.0]]).distributions(None, 10**15),
    "chain-sample-huge": lambda: MarkovChain([[0.0, 1.0], [1.0, 0.0]]).sample(10**15, np.random.default_rng(0)),
    "csr-arrays-2d": lambda: validate_csr_arrays(np.zeros((2, 2), dtype=int), np.zeros(1, dtype=int), np.ones(1), (1, 1)),
    "csr-arrays-float-indptr": lambda: validate_csr_arrays(np.zeros(2), np.zeros(1, dtype=int), np.ones(1), (1, 1)),
    "memory-huge": lambda: check_memory(2.0**80, "a test request"),
}


@pytest.mark.parametrize("name", sorted(API_CASES))
def test_api_user_error_is_a_bellmanrl_error(name):
    with pytest.raises(BellmanRLError) as info:
        API_CASES[name]()
    assert "\n" not in str(info.value) and len(str(info.value)) < 600


def test_typed_errors_name_the_kind():
    with pytest.raises(DiscountError, match="number in"):
        TabularMDP(P2, R2, "0.9")
    with pytest.raises(ModelError, match=f"atol must lie in \\[0, {MAX_ATOL:g}\\]"):
        TabularMDP(P2, R2, 0.9, atol=0.5)
    with pytest.raises(ShapeError, match="column index 7 is outside 0..1"):
        TabularMDP(_csr([1, 7], [0, 1, 2]), R2, 0.9)
    with pytest.raises(ResourceLimitError, match="needs about 1 ZiB|needs about 1.02e\\+03 EiB|PiB"):
        check_memory(2.0**70, "x")


def test_format_bytes_and_available_memory():
    assert format_bytes(300) == "300 B"
    assert format_bytes(3 * 2**30) == "3 GiB"
    avail = available_memory()
    assert avail is None or avail > 0
    check_memory(1024, "a kilobyte")  # always fits


def test_memory_limit_from_the_environment(monkeypatch):
    monkeypatch.setenv("BELLMANRL_MEMORY_LIMIT", "1M")
    assert available_memory() <= 2**20
    with pytest.raises(ResourceLimitError, match="more than the 1 MiB available"):
        check_memory(2 * 2**20, "two megabytes")


def test_k_step_distribution_streams_and_agrees_with_the_history():
    P = np.array([[0.5, 0.5, 0.0], [0.2, 0.3, 0.5], [0.0, 0.4, 0.6]])
    chain = MarkovChain(P)
    hist = chain.distributions("0", 7)
    for k in (0, 1, 2, 5, 7):
        np.testing.assert_allclose(chain.distribution("0", k), hist[k], rtol=0, atol=1e-14)
    sparse = MarkovChain(sp.csr_matrix(P))
    np.testing.assert_allclose(sparse.distribution("0", 7), hist[7], atol=1e-14)
    # a billion steps: repeated squaring on the dense chain, an early exact fixed point on the sparse one
    far = chain.distribution("0", 10**9)
    np.testing.assert_allclose(far, chain.stationary().distribution, atol=1e-12)
    np.testing.assert_allclose(sparse.distribution("0", 10**9), far, atol=1e-12)


def test_numba_cache_moves_to_a_temporary_folder_when_nothing_is_writable(monkeypatch, tmp_path):
    import bellmanrl.numba_cache as nc

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(nc, "_writable", lambda folder: False)
    monkeypatch.setattr(nc.tempfile, "gettempdir", lambda: str(tmp_path))
    chosen = ensure_writable_cache()
    assert chosen is not None and chosen.startswith(str(tmp_path))
    import os

    assert os.environ["NUMBA_CACHE_DIR"] == chosen
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/mine")
    assert ensure_writable_cache() is None  # a user's own choice is kept


# ---------------------------------------------------------------------------------- fuzz
FUZZ = settings(max_examples=int(__import__("os").environ.get("FUZZ_EXAMPLES", "60")), deadline=None, suppress_health_check=[HealthCheck.too_slow])
ints = st.integers(min_value=-(2**40), max_value=2**40)


@FUZZ
@given(S=st.integers(1, 4), A=st.integers(1, 3), indices=st.lists(ints | st.integers(-3, 5), max_size=12),
       indptr=st.lists(st.integers(-3, 14), min_size=1, max_size=14), dtype=st.sampled_from([np.int32, np.int64]))
def test_fuzzed_csr_never_crashes(S, A, indices, indptr, dtype):
    m = sp.csr_matrix((S * A, S))
    m.indices = np.asarray(np.clip(indices, -(2**31), 2**31 - 1), dtype=dtype)
    m.indptr = np.asarray(indptr, dtype=dtype)
    m.data = np.full(len(indices), 1.0)
    try:
        mdp = TabularMDP(m, np.zeros((S, A)), 0.9)
    except BellmanRLError:
        return
    assert mdp.n_states == S and mdp.n_actions == A


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**30), 10**30) | st.floats(allow_nan=True, allow_subnormal=False) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=12,
)


@FUZZ
@given(changes=st.dictionaries(st.sampled_from(["gamma", "states", "actions", "terminal", "initial", "transitions",
                                                "terminal_values", "name", "format"]), json_values, max_size=3))
def test_fuzzed_model_file_is_loaded_or_refused(changes, tmp_path_factory):
    table = {"gamma": 0.9, "states": 2, "actions": 1, "transitions": [[0, 0, 1, 1.0, 1.0], [1, 0, 0, 1.0, 0.0]]}
    table.update(changes)
    path = tmp_path_factory.mktemp("fuzz") / "m.json"
    path.write_text(json.dumps(table), encoding="utf-8")
    try:
        load_model(path)
    except BellmanRLError:
        pass


@FUZZ
@given(P=json_values, states=json_values)
def test_fuzzed_chain_file_is_loaded_or_refused(P, states, tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "c.json"
    path.write_text(json.dumps({"P": P, "states": states}), encoding="utf-8")
    try:
        load_chain(path)
    except BellmanRLError:
        pass


@FUZZ
@given(raw=st.binary(max_size=64))
def test_fuzzed_bytes_as_model_files_are_refused(raw, tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    for name in ("m.json", "m.toml", "m.npz"):
        (folder / name).write_bytes(raw)
        try:
            load_model(folder / name)
        except BellmanRLError:
            pass
