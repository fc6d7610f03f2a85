"""Krylov solvers for the policy's linear system ``(I - gamma P_pi) v = r_pi``, checked in the sup norm.

Two methods share the right preconditioner of a constant deflation (:func:`constant_deflation_coefficient`)
and the buffers (:class:`GmresWork`):

- :func:`richardson`, deflated Richardson iteration ``x <- x + M^{-1} (b - A x)``: one product and
  one vector update a step, no Krylov basis, and each step's residual is the true one (the step
  computes it, with its norms, in one pass: :func:`kernels.policy_residual`). Its residual shrinks
  by the spectral radius of ``gamma (P_pi - 1 u^T)`` a step, which on a well-mixing chain is
  what GMRES reaches too: the spectrum of a random model's ``I - gamma P_pi`` (deflated) fills a
  disk around 1, and for a disk the best polynomial is Richardson's ``(1 - z)^k``. Measured on a
  random 1,000,000-state model: about 0.57 a product for both, so GMRES's Gram-Schmidt passes
  (a third of a solve's time there) bought nothing. On a slowly mixing chain (a grid, a
  nearly decomposable model) the radius is close to ``gamma`` and Richardson would take
  thousands of products: it hands over to GMRES as soon as it contracts slower than
  ``RICHARDSON_MAX_RATE``.
- :func:`gmres`, restarted GMRES. Why our own: the certificates of the planning solvers are
  sup-norm Bellman residuals, while GMRES minimizes the 2-norm; this version stops a cycle on a
  2-norm estimate, then checks the true sup-norm residual and continues until it is below the
  asked tolerance. Orthogonalization is classical Gram-Schmidt, done twice (CGS2, as stable as
  modified Gram-Schmidt) where one pass would cancel much, with the basis held as rows of one
  array, so every step is one sparse product and two or three fused passes over the basis
  (:func:`kernels.project`; Saad & Schultz 1986; Giraud et al. 2005 for CGS2; Daniel et al.
  1976 for the test). The constant deflation is applied inside the products, and the buffers
  can be reused across solves, so a step allocates nothing of size n. The basis products run
  in Numba's threads, not BLAS's, so two thread pools never fight over the cores.

The operator ``I - gamma P_pi`` of a random model has one eigenvalue near ``1 - gamma`` (the
constant direction) and the rest in a disk around 1, so either method needs a few dozen
products where plain evaluation sweeps need thousands.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bellmanrl.planning import kernels


#: A Gram-Schmidt step is repeated (CGS2) when subtracting the projection leaves less than this
#: fraction of the vector's norm. A single pass loses orthogonality in proportion to
#: ``||w|| / ||w - V h||``, at most 1 / 0.3 a step here; over a cycle of 20 steps on a basis that
#: is discarded at the restart, and under the checked true residual, that is harmless.
REORTHOGONALIZE = 0.3

#: :func:`richardson` hands over to GMRES when its residual's 2-norm shrinks by less than this
#: factor a product on two steps in a row (or grows). Above it GMRES's smaller product count
#: is worth its Gram-Schmidt passes: a GMRES step costs about 1.5 Richardson steps at the
#: basis sizes of a policy evaluation (one product plus passes over ~5-10 basis vectors).
RICHARDSON_MAX_RATE = 0.7


class GmresWork:
    """Buffers of :func:`gmres` for systems of ``n`` unknowns and a basis of ``restart`` vectors.

    A solver that runs many solves of one size (policy iteration: one per policy) makes one and
    passes it to every call: the ``(restart + 1) x n`` basis is then faulted in once, not per
    solve (at a million states a fresh basis cost as much as two sparse products a solve), and
    only when GMRES runs at all (untouched pages cost nothing).

    ``richardson_slow`` remembers that a :func:`richardson` phase handed over for contracting too
    slowly, so that the next solve on the same buffers (the next policy of a slowly mixing
    model) goes to GMRES at once instead of spending its first products finding that out again.
    """

    def __init__(self, n: int, restart: int = 20):
        self.restart = max(1, min(int(restart), int(n)))
        self.basis = np.empty((self.restart + 1, int(n)))
        self.r = np.empty(int(n))
        self.dx = np.empty(int(n))
        self.richardson_slow = False


def gmres(
    matvec: Callable[[np.ndarray, float, np.ndarray], np.ndarray],
    b: np.ndarray,
    x0: np.ndarray,
    atol_inf: float,
    restart: int = 20,
    max_matvecs: int = 3000,
    r0: np.ndarray | None = None,
    deflation: float = 0.0,
    work: GmresWork | None = None,
) -> tuple[np.ndarray, float, int]:
    """Solve ``A x = b`` until ``||b - A x||_inf <= atol_inf``.

    Parameters
    ----------
    matvec : callable
        ``(v, shift, out) -> A (v + shift 1)``, written into ``out`` and returned.
    b, x0 : numpy.ndarray
        Right-hand side and start vector (warm start).
    atol_inf : float
        Sup-norm residual to reach.
    restart : int
        Krylov basis size per cycle (that of ``work`` when it is given).
    max_matvecs : int
        Budget of operator applications.
    r0 : numpy.ndarray, optional
        ``b - A x0`` when the caller already has it (saves one product).
    deflation : float
        ``c`` of the right preconditioner ``M^{-1} v = v + c mean(v) 1`` (0: none; see
        :func:`constant_deflation_coefficient`). GMRES runs on ``A M^{-1}``, whose products are
        ``matvec(v, c mean(v))``: the mean of each basis vector comes out of its Gram-Schmidt pass.
    work : GmresWork, optional
        Buffers to reuse (their contents are overwritten).

    Returns
    -------
    x, residual_inf, matvecs
        The solution, its checked sup-norm residual and the number of products used. The caller
        compares the residual with ``atol_inf`` (it is above it only when the budget ran out).
    """
    n = b.shape[0]
    x = np.array(x0, dtype=np.float64, copy=True)
    if work is None or work.basis.shape[1] != n:
        work = GmresWork(n, restart)
    m = work.restart
    basis, r, dx = work.basis, work.r, work.dx
    H = np.zeros((m + 1, m))
    cs, sn = np.zeros(m), np.zeros(m)
    means = np.zeros(m + 1)  # mean of each basis vector (for the deflation shift)
    c = float(deflation)
    used = 0
    # 2-norm target of a cycle: loose at first (sup norm is usually ~sqrt(n) times smaller),
    # tightened whenever the checked sup norm says it was not enough.
    slack = max(1.0, 0.25 * np.sqrt(n))
    if r0 is None:
        np.subtract(b, matvec(x, 0.0, r), out=r)
        used += 1
    else:
        r[:] = r0
    norm2, res_inf, total = kernels.norms(r) if n else (0.0, 0.0, 0.0)
    while res_inf > atol_inf and used < max_matvecs:
        beta = norm2
        target = max(atol_inf * slack, 1e-300)
        np.multiply(r, 1.0 / beta, out=basis[0])
        means[0] = total / beta / n
        g = np.zeros(m + 1)
        g[0] = beta
        H[:] = 0.0
        j_done = 0
        for j in range(m):
            w = matvec(basis[j], c * means[j], basis[j + 1])  # the next vector is made in place
            used += 1
            h, w_norm, _ = kernels.project(basis, j + 1, w)  # coefficients and ||w||
            # By Pythagoras, subtracting h leaves ||w||^2 - |h|^2. Where that keeps at least
            # REORTHOGONALIZE of w's norm, the subtraction cancels little and one pass is as
            # orthogonal as two (Daniel, Gragg, Kaufman & Stewart 1976); else CGS2.
            if w_norm * w_norm - float(h @ h) >= (REORTHOGONALIZE * w_norm) ** 2:
                _, hn, w_sum = kernels.project(basis, j + 1, w, h, dots=False)  # subtract; norm, sum
            else:
                h2, _, _ = kernels.project(basis, j + 1, w, h)  # subtract and take them again,
                _, hn, w_sum = kernels.project(basis, j + 1, w, h2, dots=False)  # subtract those; norm, sum
                h += h2
            col = np.empty(j + 2)
            col[: j + 1] = h
            col[j + 1] = hn
            for i in range(j):  # previous Givens rotations
                a, cc = col[i], col[i + 1]
                col[i] = cs[i] * a + sn[i] * cc
                col[i + 1] = -sn[i] * a + cs[i] * cc
            denom = np.hypot(col[j], col[j + 1])
            cs[j], sn[j] = (1.0, 0.0) if denom == 0.0 else (col[j] / denom, col[j + 1] / denom)
            col[j] = denom
            col[j + 1] = 0.0
            g[j + 1] = -sn[j] * g[j]
            g[j] = cs[j] * g[j]
            H[: j + 2, j] = col
            j_done = j + 1
            if abs(g[j + 1]) <= target or hn == 0.0 or used >= max_matvecs:
                break
            w *= 1.0 / hn
            means[j + 1] = w_sum / hn / n
        k = j_done
        y = _upper_solve(H[:k, :k], g[:k])
        if c == 0.0:
            kernels.subtract_combination(basis, k, -y, x)
        else:  # x += M^{-1} (basis[:k]^T y), the preconditioner's mean taken from the basis means
            dx[:] = 0.0
            kernels.subtract_combination(basis, k, -y, dx)
            x += dx
            x += c * float(means[:k] @ y)
        np.subtract(b, matvec(x, 0.0, r), out=r)
        used += 1
        norm2, new_inf, total = kernels.norms(r)
        if new_inf > atol_inf and abs(g[k]) <= target:  # the 2-norm target was too loose
            slack = max(1.0, slack * 0.5 * atol_inf / new_inf)
        res_inf = new_inf
    return x, res_inf, used


def richardson(
    residual: Callable[[np.ndarray, np.ndarray], tuple[float, float, float]],
    x0: np.ndarray,
    atol_inf: float,
    max_matvecs: int = 3000,
    r0: np.ndarray | None = None,
    deflation: float = 0.0,
    work: GmresWork | None = None,
    max_rate: float = RICHARDSON_MAX_RATE,
) -> tuple[np.ndarray, np.ndarray, float, int, bool]:
    """Deflated Richardson iteration ``x <- x + M^{-1} (b - A x)`` until ``||b - A x||_inf <= atol_inf``.

    ``M^{-1} v = v + c mean(v) 1`` (``c = deflation``), so the step is ``x += r + c mean(r)``; for a
    stochastic ``P`` the residual then evolves as ``r <- gamma (P - 1 u^T) r``: the constant
    direction, which plain evaluation sweeps shrink only by ``gamma`` a sweep, is gone after one
    step. Every residual is computed from its iterate (never by recurrence), so the one the
    stopping test sees is the true one.

    Parameters
    ----------
    residual : callable
        ``(x, out) -> (||r||_2, ||r||_inf, sum(r))`` with ``r = b - A x`` written into ``out``
        (one pass: :func:`kernels.policy_residual`).
    x0 : numpy.ndarray
        Start vector (warm start; copied).
    atol_inf : float
        Sup-norm residual to reach.
    max_matvecs : int
        Budget of operator applications.
    r0 : numpy.ndarray, optional
        ``b - A x0`` when the caller already has it (saves one product).
    deflation : float
        ``c`` of the preconditioner (0: none; see :func:`constant_deflation_coefficient`).
    work : GmresWork, optional
        Buffers to reuse (its ``r`` holds the residual on return); its ``richardson_slow`` is
        set when this phase hands over.
    max_rate : float
        Hand over when the residual's 2-norm shrinks by less than this a step, twice in a row,
        or grows.

    Returns
    -------
    x, r, residual_inf, matvecs, slow
        The iterate, its residual ``b - A x`` (true, float64), that residual's sup norm, the
        products used, and whether the phase stopped for contracting too slowly (the caller
        then continues with :func:`gmres` from ``x`` and ``r``). Neither slow nor below
        ``atol_inf``: the budget ran out.
    """
    n = x0.shape[0]
    x = np.array(x0, dtype=np.float64, copy=True)
    r = work.r if work is not None and work.r.shape[0] == n else np.empty(n)
    c = float(deflation)
    used = 0
    if r0 is None:
        norm2, res_inf, total = residual(x, r)
        used += 1
    else:
        r[:] = r0
        norm2, res_inf, total = kernels.norms(r) if n else (0.0, 0.0, 0.0)
    slow_steps = 0
    while res_inf > atol_inf and used < max_matvecs:
        kernels.add_shifted(x, r, c * total / n)  # x += M^{-1} r
        new2, res_inf, total = residual(x, r)
        used += 1
        rate = new2 / norm2 if norm2 > 0.0 else 0.0
        norm2 = new2
        slow_steps = slow_steps + 1 if rate > max_rate else 0
        if res_inf > atol_inf and (rate >= 1.0 or slow_steps >= 2):
            if work is not None:
                work.richardson_slow = True
            return x, r, res_inf, used, True
    return x, r, res_inf, used, False


def constant_deflation_coefficient(gamma: float) -> float:
    """``c = gamma / (1 - gamma)`` of the right preconditioner ``M^{-1} v = v + c mean(v) 1``.

    For a stochastic ``P``, ``(I - gamma P) M^{-1} = I - gamma (P - 1 u^T)`` with ``u = 1/n``; by
    Brauer's theorem this moves the eigenvalue ``1 - gamma`` of the constant direction to 1 and
    leaves the others, so restarted GMRES does not have to rediscover it every cycle. With
    terminal states it is merely a (harmless) preconditioner. 0 for ``gamma >= 1`` (none).
    """
    return gamma / (1.0 - gamma) if gamma < 1.0 else 0.0


def _upper_solve(R: np.ndarray, g: np.ndarray) -> np.ndarray:
    k = R.shape[0]
    y = np.zeros(k)
    for i in range(k - 1, -1, -1):
        d = R[i, i]
        y[i] = 0.0 if d == 0.0 else (g[i] - R[i, i + 1:] @ y[i + 1:]) / d
    return y
