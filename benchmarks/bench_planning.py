"""Planning benchmark: bellmanrl's solvers against pymdptoolbox, and a million-state model.

Random sparse MDPs (S states, 4 actions, 4 successors per (s, a), gamma 0.99, seeded; see
``bellmanrl.planning.random_models.random_sparse_mdp``). Every V is residual-checked here, by
one independent backup: ``||T V - V||_inf`` against the epsilon-optimality threshold
``epsilon (1 - gamma) / (2 gamma)``.

Part 1 (S = 10,000, run second) runs bellmanrl and pymdptoolbox in the same process:
- pymdptoolbox's ``ValueIteration`` as shipped: it stops on the *span* of ``V_k+1 - V_k`` and
  its V fails the residual check (reported);
- pymdptoolbox's same value-iteration loop continued (its stopping test disabled) for the
  number of sweeps the residual test needs: its time to an epsilon-optimal V;
- pymdptoolbox's input check (``mdptoolbox.util.check``) is timed apart: on current NumPy it
  densifies each sparse (S, S) matrix (a sparse-minus-dense broadcast) and warns on ``>= 0``.

Part 2 (S = 1,000,000, 16 million transitions, run first so its peak memory is its own): bellmanrl's policy iteration (Krylov
evaluation: deflated Richardson, GMRES where it would contract slowly; compiled parallel kernels)
to epsilon = 1e-6, with memory and effective bandwidth, beside plain SciPy value iteration
measured for a few sweeps and extrapolated.

Run: ``.venv/bin/python benchmarks/bench_planning.py`` (``--quick`` for a small run;
``--skip-peer`` for part 2 alone, the S = 1,000,000 goal line, in about a minute).
"""

from __future__ import annotations

import argparse
import os
import resource
import time
import warnings

import numpy as np

from _record import BenchmarkRecord, parse_recorded


def rss_gib() -> float:
    """Peak resident memory of this process so far, GiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def bellman_residual(mdp, V) -> float:
    """``||T V - V||_inf`` by one independent SciPy backup."""
    V = np.asarray(V, dtype=np.float64)
    return float(np.max(np.abs(mdp.q_from_v(V).max(axis=1) - V)))


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} (1 min), {five:.1f} (5 min) on {os.cpu_count()} cores"


def timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


# ---------------------------------------------------------------------- part 1
def versus_pymdptoolbox(S: int, eps: float, seed: int, record: BenchmarkRecord) -> None:
    import scipy.sparse as sp

    from bellmanrl.planning import policy_iteration, value_iteration, vi_threshold
    from bellmanrl.planning.random_models import random_sparse_mdp

    print(f"\n== Part 1: S = {S:,}, 4 actions, 4 successors, gamma 0.99, epsilon {eps:g} ({load()})")
    mdp = random_sparse_mdp(S, seed=seed)
    thr = vi_threshold(eps, mdp.gamma)
    print(f"model: {mdp}; residual threshold epsilon(1-gamma)/(2 gamma) = {thr:.3g}")

    # Warm the compiled kernels (loaded from Numba's cache after the first run) on another model.
    policy_iteration(random_sparse_mdp(64, seed=seed + 1), evaluation="krylov")
    value_iteration(random_sparse_mdp(64, seed=seed + 1))

    ours = {}
    for name, kw in [("policy iteration (Krylov)", dict(fn=policy_iteration, evaluation="krylov")),
                     ("policy iteration (auto)", dict(fn=policy_iteration)),
                     ("value iteration (Gauss-Seidel)", dict(fn=value_iteration, method="gauss-seidel")),
                     ("value iteration (Jacobi)", dict(fn=value_iteration, method="jacobi"))]:
        fn = kw.pop("fn")
        best = None
        for _ in range(3):
            res, dt = timed(fn, mdp, epsilon=eps, **kw)
            best = dt if best is None else min(best, dt)
        r = bellman_residual(mdp, res.V)
        ours[name] = (best, res, r)
        print(f"bellmanrl {name:32s}: {best * 1e3:9.1f} ms  iterations {res.iterations:5d}  "
              f"||TV-V|| = {r:.2e} ({'PASS' if r <= thr else 'FAIL'})  converged={res.converged}")
        record.add(states=S, solver=f"bellmanrl {name}", seconds=round(best, 4), iterations=res.iterations,
                   residual=float(f"{r:.2e}"), check="PASS" if r <= thr else "FAIL")
    V_star = ours["policy iteration (Krylov)"][1].V
    jacobi_sweeps = ours["value iteration (Jacobi)"][1].iterations

    try:
        import mdptoolbox.mdp
        import mdptoolbox.util
    except ImportError:
        print("pymdptoolbox is not installed (pip install '.[bench]'): peer skipped")
        return
    A = mdp.n_actions
    P = [sp.csr_matrix(mdp.P_csr[a::A]) for a in range(A)]  # their layout: A matrices (S, S)
    R = mdp.r_sa.copy()  # (S, A) expected rewards
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rss0 = rss_gib()
        _, t_check = timed(mdptoolbox.util.check, P, R)
        kinds = sorted({type(w.message).__name__ for w in caught})
    print(f"pymdptoolbox util.check (input validation): {t_check:.2f} s, peak RSS {rss0:.2f} -> {rss_gib():.2f} GiB "
          f"(its row-sum test broadcasts an (S,1) matrix against (S,): a dense S x S array per action); "
          f"warnings: {', '.join(kinds) or 'none'}")
    record.add(states=S, solver="pymdptoolbox util.check (input validation)", seconds=round(t_check, 2))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vi, t_build = timed(mdptoolbox.mdp.ValueIteration, P, R, mdp.gamma, epsilon=eps)
    print(f"pymdptoolbox ValueIteration constructor (check + iteration bound): {t_build:.2f} s (max_iter {vi.max_iter})")
    record.add(states=S, solver="pymdptoolbox ValueIteration constructor", seconds=round(t_build, 2))
    _, t_run = timed(vi.run)
    V_peer = np.array(vi.V)
    r_peer = bellman_residual(mdp, V_peer)
    print(f"pymdptoolbox ValueIteration.run as shipped: {t_run * 1e3:9.1f} ms  iterations {vi.iter:5d}  "
          f"||TV-V|| = {r_peer:.2e} ({'PASS' if r_peer <= thr else 'FAIL'}); "
          f"max|V - V*| = {np.max(np.abs(V_peer - V_star)):.3g}: it stopped on the span of V_k+1 - V_k")
    record.add(states=S, solver="pymdptoolbox ValueIteration.run as shipped", seconds=round(t_run, 4), iterations=vi.iter,
               residual=float(f"{r_peer:.2e}"), check="PASS" if r_peer <= thr else "FAIL")

    # The same loop, its span test disabled, for as many sweeps as the residual test needs
    # (the constructed object is reused: run() starts again from V = 0).
    vi2 = vi
    vi2.thresh = 0.0
    n = jacobi_sweeps
    while True:
        vi2.max_iter, vi2.iter, vi2.V = n, 0, np.zeros(S)
        _, t_full = timed(vi2.run)
        V2 = np.array(vi2.V)
        r2 = bellman_residual(mdp, V2)
        if r2 <= thr or n > 4 * jacobi_sweeps:
            break
        n += max(1, n // 20)
    print(f"pymdptoolbox value iteration to an epsilon-optimal V: {t_full * 1e3:9.1f} ms  iterations {vi2.iter:5d}  "
          f"||TV-V|| = {r2:.2e} ({'PASS' if r2 <= thr else 'FAIL'})")
    record.add(states=S, solver="pymdptoolbox value iteration to the residual test", seconds=round(t_full, 4),
               iterations=vi2.iter, residual=float(f"{r2:.2e}"), check="PASS" if r2 <= thr else "FAIL")
    t_ours = ours["policy iteration (Krylov)"][0]
    print(f"RATIO time to epsilon-optimal V, pymdptoolbox VI run / bellmanrl PI: {t_full / t_ours:8.1f}x "
          f"({t_full:.3f} s vs {t_ours:.4f} s)")
    print(f"RATIO including pymdptoolbox's constructor (check + bound):      {(t_full + t_build) / t_ours:8.1f}x")
    t_j = ours["value iteration (Jacobi)"][0]
    print(f"RATIO same algorithm (Jacobi VI, {jacobi_sweeps} vs {vi2.iter} sweeps): {t_full / t_j:8.1f}x")


# ---------------------------------------------------------------------- part 2
#: The S = 1,000,000 solve's target, seconds.
GOAL_MILLION_S = 3.0


def pol_choice(res, S: int) -> np.ndarray:
    """The solver's policy as state-indexed actions (for timing the policy-row extraction)."""
    return np.ascontiguousarray(res.policy, dtype=np.int64).reshape(S)


def million(S: int, eps: float, seed: int, scipy_sweeps: int, record: BenchmarkRecord) -> None:
    import numba

    from bellmanrl.planning import kernels, policy_iteration, vi_threshold
    from bellmanrl.planning.random_models import random_sparse_mdp

    print(f"\n== Part 2: S = {S:,} (16 transitions per state), gamma 0.99, epsilon {eps:g} "
          f"({load()}, {numba.get_num_threads()} Numba threads)")
    mdp, t_build = timed(random_sparse_mdp, S, seed=seed)
    thr = vi_threshold(eps, mdp.gamma)
    arr = kernels.effective_arrays(mdp)
    model_bytes = sum(a.nbytes for a in (arr.indptr, arr.indices, arr.data, arr.reward))
    print(f"model: {mdp} built in {t_build:.1f} s; solver arrays {model_bytes / 2**30:.2f} GiB; "
          f"peak RSS so far {rss_gib():.2f} GiB")
    # Warm the kernels (loaded from Numba's cache after the first run) on a model large enough
    # for the parallel ones (200,000 states: policy rows too are above PARALLEL_MIN_ROWS).
    policy_iteration(random_sparse_mdp(max(kernels.PARALLEL_MIN_ROWS, min(S, 200_000)), seed=seed + 1),
                     evaluation="krylov")

    res, dt = timed(policy_iteration, mdp, epsilon=eps, evaluation="krylov")
    for _ in range(2):  # the fastest of three solves: the machine is shared
        res2, dt2 = timed(policy_iteration, mdp, epsilon=eps, evaluation="krylov")
        if dt2 < dt:
            res, dt = res2, dt2
    r = bellman_residual(mdp, res.V)
    matvecs = res.extra["krylov_iterations"]
    passes = res.iterations  # one improvement pass per evaluation (the last one gives the final Q)
    nnz, nnz_pi = arr.data.size, S * 4
    # a product reads per transition its probability, index and the gathered value; per state the
    # row pointer, the state's own value and reward, and writes the residual
    bytes_moved = passes * (nnz * (8 + 4 + 8) + S * 4 * 8) + matvecs * (nnz_pi * (8 + 4 + 8) + S * 32)
    print(f"bellmanrl policy iteration (Krylov): {dt:.2f} s  evaluations {res.iterations}  products {matvecs}  "
          f"||TV-V|| = {r:.2e} ({'PASS' if r <= thr else 'FAIL'}, threshold {thr:.3g})  converged={res.converged}")
    print(f"  memory: peak RSS {rss_gib():.2f} GiB; effective bandwidth {bytes_moved / dt / 1e9:.1f} GB/s "
          f"({bytes_moved / 1e9:.1f} GB of CSR data, indices and gathered values touched)")
    record.add(states=S, solver="bellmanrl policy iteration (Krylov)", seconds=round(dt, 2), iterations=res.iterations,
               residual=float(f"{r:.2e}"), check="PASS" if r <= thr else "FAIL", peak_rss_gib=round(rss_gib(), 2))

    # Where the time goes: the solve's products and sweeps at their own measured cost. A product
    # is a Richardson step's residual pass (the residual and its norms in one pass); the policy's
    # rows are extracted in full once (the start policy), later only where an action changed.
    pol = kernels.deterministic_policy_arrays(arr, pol_choice(res, S))
    Vw = np.asarray(res.V, dtype=np.float64)
    out = np.empty(S)
    t_sweep = min(timed(kernels.optimality_sweep, arr, Vw, mdp.gamma, out)[1] for _ in range(3))
    t_prod = min(timed(kernels.policy_residual, pol, Vw, mdp.gamma, pol.reward, out)[1] for _ in range(5))
    t_rows = min(timed(kernels.deterministic_policy_arrays, arr, pol_choice(res, S), pol)[1] for _ in range(3))
    floor = matvecs * t_prod + passes * t_sweep
    print(f"  where the time goes: a full Bellman sweep {t_sweep * 1e3:.0f} ms x {passes} (improvement passes) + "
          f"a policy product {t_prod * 1e3:.1f} ms x {matvecs} (Richardson's residual passes; GMRES's products "
          f"where it took over) = {floor:.2f} s; the start policy's rows {t_rows * 1e3:.0f} ms; the rest "
          f"({max(dt - floor - t_rows, 0):.2f} s) is the changed rows, the Richardson updates, vector bookkeeping "
          f"and waiting for a shared core")
    record.add(states=S, solver="of which: Bellman sweeps + policy products at their measured cost",
               seconds=round(floor, 2), sweep_ms=round(t_sweep * 1e3, 1), product_ms=round(t_prod * 1e3, 1),
               sweeps=passes, products=matvecs)
    met = dt <= GOAL_MILLION_S and S >= 1_000_000  # the goal is stated for a million states
    print(f"GOAL S = {S:,} policy iteration to epsilon {eps:g}, residual-checked, in at most {GOAL_MILLION_S:g} s: "
          f"{dt:.2f} s, {'MET' if met and r <= thr else 'NOT MET'} in this run ({load()})")
    record.add(states=S, solver=f"goal: at most {GOAL_MILLION_S:g} s", seconds=round(dt, 2),
               met="met" if met and r <= thr else "not met")

    # Plain SciPy value iteration for comparison: a few sweeps, extrapolated to the sweeps it needs.
    P = mdp.P_csr
    r_sa = mdp.r_sa.ravel()
    V = np.zeros(S)
    t0 = time.perf_counter()
    for _ in range(scipy_sweeps):
        V = (r_sa + mdp.gamma * (P @ V)).reshape(S, 4).max(axis=1)
    per = (time.perf_counter() - t0) / scipy_sweeps
    from bellmanrl.planning.value_iteration import sweeps_needed

    need = sweeps_needed(1.0, thr, mdp.gamma)  # first residual ~ max r = 1
    print(f"plain SciPy value iteration: {per * 1e3:.0f} ms per sweep x ~{need} sweeps to the threshold = "
          f"~{per * need:.0f} s (extrapolated from {scipy_sweeps} sweeps)")
    print(f"RATIO plain SciPy VI (extrapolated) / bellmanrl PI: {per * need / dt:.0f}x")
    print(f"GOAL the peer (plain SciPy VI, extrapolated) over bellmanrl PI: {per * need / dt:.0f}x")
    record.add(states=S, solver=f"plain SciPy value iteration, {need} sweeps extrapolated from {scipy_sweeps}",
               seconds=round(per * need, 1), iterations=need)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes (S = 1,000 and 50,000)")
    ap.add_argument("--states", type=int, default=10_000, help="states of part 1 (default 10,000)")
    ap.add_argument("--large", type=int, default=1_000_000, help="states of part 2 (default 1,000,000)")
    ap.add_argument("--epsilon", type=float, default=1e-6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-peer", action="store_true", help="skip part 1 (part 2 alone: the S = 1,000,000 goal)")
    ap.add_argument("--skip-large", action="store_true", help="skip part 2")
    args, record = parse_recorded(ap, "bench_planning")
    small, large, sweeps = (1_000, 50_000, 3) if args.quick else (args.states, args.large, 5)
    print(f"bench_planning: {load()}")
    # The large model first, so its peak memory is not pymdptoolbox's densified input check.
    if not args.skip_large:
        million(large, args.epsilon, args.seed, sweeps, record)
    if not args.skip_peer:
        versus_pymdptoolbox(small, args.epsilon, args.seed, record)
    if args.json:
        print(f"wrote {record.write(args.json)}")


if __name__ == "__main__":
    main()
