"""The compiled path of ``learn``: all seeds of a run in the kernels of :mod:`bellmanrl.tabular.kernels`."""

from __future__ import annotations

import time

import numpy as np

from bellmanrl.errors import ConfigError
from bellmanrl.mdp.model import policy_matrix
from bellmanrl.tabular import kernels


def run_fast(spec, mdp, config, seed_list, gamma, max_steps, track_every, policy, threads, behaviour=None,
             initial=None):
    """Run ``seed_list`` on the model's arrays; returns the tables, curves and timings :func:`finish` reads."""
    arr = mdp.sampling_arrays()
    S, A, K, E = mdp.n_states, mdp.n_actions, len(seed_list), config.episodes
    n_snap = E // track_every if track_every else 0
    rng = kernels.seed_states(seed_list)
    returns = np.zeros((K, E))
    lengths = np.zeros((K, E), dtype=np.int64)
    if threads is not None and int(threads) < 1:
        raise ConfigError(f"threads must be at least 1, got {threads}")
    common = dict(alpha_params=config.alpha_rate().params(), n=config.n_step, lam=config.lambda_,
                  replacing=config.trace == "replacing", planning_steps=config.planning_steps, kappa=config.kappa,
                  theta=config.theta, epsilon=config.epsilon, ordinary=config.importance_sampling == "ordinary")
    if spec.kind == "control":
        expl = config.exploration_strategy()
        common.update(kind=expl.kind, expl=expl.schedule.params())
        T = np.full((K, S, A), float(config.q_init))
        if initial is not None:
            T[:] = initial
        # Double Q's second table (the others get a table of the same shape, unused)
        T2 = T.copy() if spec.tables == 2 else np.zeros((K, S, A))
    else:
        pol = np.full((S, A), 1.0 / A) if policy is None else policy_matrix(policy, S, A)
        b = np.full((S, A), 1.0 / A) if behaviour is None else policy_matrix(behaviour, S, A)
        common.update(policy_cum=np.cumsum(pol, axis=1), target=pol, behaviour=b)
        T = np.full((K, S), float(config.q_init))
        if initial is not None:
            T[:] = initial
        T2 = T
    snaps = np.zeros((K, n_snap) + T.shape[1:])

    def call(episodes, Ta, T2a, ret, lens, sn, st):
        params = kernels.kernel_params(gamma, episodes, max_steps, track_every, **common)
        kernels.run_seeds(spec.code, arr, params, st, Ta, T2a, ret, lens, sn, threads=threads)

    t0 = time.perf_counter()  # compiles (or loads from Numba's cache) on one seed and no episode
    call(0, T[:1].copy(), T2[:1].copy(), returns[:1, :0].copy(), lengths[:1, :0].copy(), snaps[:1].copy(),
         rng[:1].copy())
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    call(E, T, T2, returns, lengths, snaps, rng)
    wall = time.perf_counter() - t0
    control = spec.kind == "control"
    if spec.tables == 2:
        T = (T + T2) / 2.0
    return {"Q_seeds": T if control else None, "V_seeds": None if control else T, "returns": returns,
            "lengths": lengths, "snaps": snaps, "wall": wall, "compile_s": compile_s, "states": list(range(S))}
