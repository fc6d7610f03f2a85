"""Stationary distributions: GTH elimination against exact rational answers on nearly decoupled chains."""

import json
from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp

from bellmanrl.cli.main import main
from bellmanrl.errors import ModelError
from bellmanrl.mdp.chain import MarkovChain, gth_stationary, is_doubly_stochastic, iterative_stationary


def exact_stationary(P) -> list[Fraction]:
    """pi P = pi, sum pi = 1 solved in exact rationals (Gauss-Jordan over Fractions, from the floats' exact values)."""
    n = len(P)
    F = [[Fraction(float(x)) for x in row] for row in P]
    # rows: (P^T - I) with the last equation replaced by sum(pi) = 1
    M = [[F[j][i] - (1 if i == j else 0) for j in range(n)] + [Fraction(0)] for i in range(n)]
    M[-1] = [Fraction(1)] * n + [Fraction(1)]
    for c in range(n):
        piv = next(r for r in range(c, n) if M[r][c] != 0)
        M[c], M[piv] = M[piv], M[c]
        M[c] = [x / M[c][c] for x in M[c]]
        for r in range(n):
            if r != c and M[r][c] != 0:
                M[r] = [a - M[r][c] * b for a, b in zip(M[r], M[c])]
    return [M[i][n] for i in range(n)]


def decoupled(e: float) -> np.ndarray:
    """Two halves {0, 1} and {2, 3} of a symmetric chain joined by probability e (exact in binary for e = 2^-k)."""
    return np.array([[1 - e, e, 0, 0], [0.5, 0.5 - e, e, 0], [0, e, 0.5 - e, 0.5], [0, 0, e, 1 - e]])


@pytest.mark.parametrize("k", [20, 30, 40, 50])
def test_gth_on_nearly_decoupled_chain_matches_exact_rationals(k):
    """Coupling 2^-30 ~ 1e-9: replacing a row of (P - I)^T gave (0, 0, 2e-9, 1); the answer is ~(0.5, e, e, 0.5)."""
    e = 2.0 ** -k
    P = decoupled(e)
    exact = np.array([float(x) for x in exact_stationary(P)])
    # by hand: pi_1 = 2 e pi_0 (flow 0 -> 1 equals 1 -> 0), symmetric, so pi_0 = 1 / (2 + 4 e)
    assert exact[0] == pytest.approx(1 / (2 + 4 * e), rel=1e-15)
    st = MarkovChain(P).stationary()
    assert st.unique and st.method == "gth"
    np.testing.assert_allclose(st.distribution, exact, rtol=1e-12, atol=0)  # every entry to relative accuracy
    assert st.residual < 1e-15
    assert st.doubly_stochastic is False


def test_gth_on_birth_death_chains_with_tiny_rates():
    """A birth-death chain whose stationary masses span 1e-36..1: each entry to relative accuracy.

    Rates are powers of two so that every row sums to exactly 1 in binary, and the rational
    answer is the answer for the very matrix the solver sees: pi_{i+1} / pi_i = up / down.
    """
    n, up, down = 8, 2.0 ** -17, 0.5
    P = np.zeros((n, n))
    for i in range(n):
        if i + 1 < n:
            P[i, i + 1] = up
        if i > 0:
            P[i, i - 1] = down
        P[i, i] = 1 - P[i].sum()
    exact = np.array([float(x) for x in exact_stationary(P)])
    assert all(sum(Fraction(x) for x in row) == 1 for row in P)
    pi = gth_stationary(P)
    np.testing.assert_allclose(pi, exact, rtol=1e-12, atol=0)
    assert pi[-1] == pytest.approx(pi[0] * 2.0 ** (-16 * (n - 1)), rel=1e-12) and pi[-1] < 1e-30


def test_iterative_method_certifies_its_residual():
    rng = np.random.default_rng(0)
    P = rng.random((30, 30)) * (rng.random((30, 30)) < 0.2)
    P += np.eye(30, k=1) + np.eye(30, k=-29)  # a ring keeps it irreducible
    P /= P.sum(axis=1, keepdims=True)
    pi, residual, iters, ok = iterative_stationary(sp.csr_matrix(P), tol=1e-13)
    assert ok and residual < 1e-13 and iters > 1
    assert float(np.abs(pi @ P - pi).sum()) == pytest.approx(residual, abs=1e-14)
    np.testing.assert_allclose(pi, gth_stationary(P), atol=1e-12)
    st = MarkovChain(P).stationary(method="iterative", tol=1e-13)
    assert st.method == "iterative" and st.residual < 1e-13
    _, res, _, ok = iterative_stationary(sp.csr_matrix(decoupled(2.0 ** -30)) @ sp.eye(4), tol=1e-30, max_iter=50)
    assert not ok and res > 0  # an impossible target is reported, not claimed
    with pytest.raises(ModelError, match="stationary method"):
        MarkovChain(P).stationary(method="solve")


def test_doubly_stochastic_chain_has_uniform_stationary():
    P = np.array([[0.2, 0.5, 0.3], [0.5, 0.3, 0.2], [0.3, 0.2, 0.5]])
    st = MarkovChain(P).stationary()
    assert st.doubly_stochastic and is_doubly_stochastic(P)
    np.testing.assert_allclose(st.distribution, [1 / 3] * 3, atol=1e-15)


def test_gth_needs_an_irreducible_block():
    with pytest.raises(ModelError, match="not irreducible"):
        gth_stationary(np.array([[0.5, 0.5], [0.0, 1.0]]))  # state 1 never returns to 0


def test_chain_cli_reports_residual_and_doubly_stochastic(tmp_path, capsys):
    f = tmp_path / "ds.json"
    f.write_text(json.dumps({"states": ["a", "b"], "P": [[0.25, 0.75], [0.75, 0.25]]}))
    assert main(["chain", str(f), "--stationary"]) == 0
    out = capsys.readouterr().out
    assert "residual ||pi P - pi||_1 = " in out and "doubly stochastic" in out
    assert main(["chain", str(f), "--stationary", "--json", "--method", "iterative"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["doubly_stochastic"] is True and d["method"] == "iterative" and d["residual"] < 1e-12
    np.testing.assert_allclose(d["stationary"], [0.5, 0.5], atol=1e-12)


def test_sparse_chain_stays_sparse_and_uses_the_iterative_method(monkeypatch):
    """A sparse chain beyond GTH_MAX_STATES: auto picks power iteration; it agrees with GTH on the dense copy."""
    import bellmanrl.mdp.chain as chain_module

    monkeypatch.setattr(chain_module, "GTH_MAX_STATES", 100)
    n, k = 400, 4
    rng = np.random.default_rng(7)
    cols = np.concatenate([rng.integers(0, n, size=(n, k)), ((np.arange(n) + 1) % n)[:, None]], axis=1)
    p = rng.random((n, k + 1)) + 0.1
    p /= p.sum(axis=1, keepdims=True)
    P = sp.csr_matrix((p.ravel(), cols.ravel(), np.arange(0, n * (k + 1) + 1, k + 1)), shape=(n, n))
    chain = MarkovChain(P)
    assert chain.is_sparse and sp.issparse(chain.P) and chain.is_irreducible()
    st = chain.stationary()
    assert st.method == "iterative" and st.unique and st.residual < 1e-12
    np.testing.assert_allclose(st.distribution, gth_stationary(P.toarray()), rtol=1e-8)
    assert MarkovChain(P.toarray()).stationary().method == "gth"
    np.testing.assert_allclose(chain.distribution(0, 3).sum(), 1.0)
    traj = chain.sample(50, np.random.default_rng(0), start=0)
    assert all(P[a, b] > 0 for a, b in zip(traj[:-1], traj[1:]))
