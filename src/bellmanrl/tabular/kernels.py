"""The fast execution path: compiled kernels that sample from a TabularMDP and learn, no Python per step.

When an environment carries its exact model, learning needs no environment object at all:
a kernel draws ``(s', r)`` from the model's flat arrays (:meth:`TabularMDP.sampling_arrays`)
and applies the update rules of :mod:`bellmanrl.tabular.updates` and the action choices of
:mod:`bellmanrl.tabular.exploration` -- the very same Python functions, compiled here with
Numba -- so the two paths share one meaning. Many independent seeds run at once, one per
thread (the compiled loops release the GIL), spread over all cores.

Randomness: each seed owns a xoroshiro128+ generator (Blackman & Vigna 2018) whose two
64-bit words come from ``numpy.random.SeedSequence(seed)``; nothing global is touched, so a
seed gives the same table whatever the number of threads.

Each algorithm's episode below mirrors its generic twin in ``q_learning.py``, ``sarsa.py``,
... line by line; read those first. One template (:func:`_seed_loop`) makes each algorithm's
loop over a seed's episodes, and one function (:func:`run_seeds`) runs any algorithm's seeds;
a run compiles (once per machine: ``cache=True``) only the algorithm it uses.

Adding an algorithm with a compiled kernel: its episode function here (a twin of the generic
one in its own file), a code, and one branch in :func:`_seed_loop` (plus, if it needs working
arrays of its own, their sizes in :func:`_workspace`).
"""

from __future__ import annotations

import os
from typing import NamedTuple
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit


# Algorithm codes of the kernels (the registry in api.py maps names to them).
CODE_Q_LEARNING, CODE_SARSA, CODE_EXPECTED_SARSA, CODE_DOUBLE_Q, CODE_MC_CONTROL = range(5)
CODE_MC_FIRST_VISIT, CODE_MC_EVERY_VISIT, CODE_TD0 = range(5, 8)
CODE_N_STEP_SARSA = 8
CODE_SARSA_LAMBDA = 9
CODE_MC_EXPLORING_STARTS = 10
CODE_OFF_POLICY_MC_PREDICTION = 11
CODE_OFF_POLICY_MC = 12
CODE_N_STEP_TD, CODE_TD_LAMBDA, CODE_TD_LAMBDA_ONLINE = 13, 14, 15
CODE_DYNA_Q, CODE_DYNA_Q_PLUS = 16, 17
CODE_PRIORITIZED_SWEEPING = 18

#: ``_nrt=True`` is Numba's default, spelled out: a function called from a step function below
#: would otherwise inherit the caller's ``_nrt=False`` and could not allocate.
_jit = njit(cache=True, nogil=True, _nrt=True)
#: The per-step functions (draws, sampled transitions, action choices, learning rates, the
#: episodes themselves) allocate nothing, so they compile without Numba's reference counting:
#: with it, every array argument and row view (``Q[s]``) of every step was an atomic increment
#: and decrement of the array's count, a dozen a step, and those made most of a step's time
#: (Q-learning on slippery FrozenLake: about 140 ns a step with them, under 30 ns without).
#: Safe because nothing they make outlives the call: they return numbers, never a view, and the
#: caller holds every array they are given.
_step = njit(cache=True, nogil=True, _nrt=False)

# The shared pure functions: marked ``register_jitable`` where they are defined, so the
# kernels compile them inline while Python callers get the plain functions.
from bellmanrl.tabular.exploration import (  # noqa: E402
    boltzmann_action,
    greedy_action,
    boltzmann_probs,
    epsilon_greedy_action,
    epsilon_greedy_probs,
    ucb_action,
)
from bellmanrl.tabular.schedules import schedule_value  # noqa: E402
from bellmanrl.tabular.updates import (  # noqa: E402
    double_q_update,
    expected_sarsa_update,
    expected_value,
    importance_sampling_backup,
    lambda_returns_into,
    mc_update,
    move_toward,
    n_step_return,
    ordinary_is_update,
    q_learning_update,
    row_argmax,
    row_max,
    sarsa_update,
    td0_update,
    trace_bump,
    weighted_is_update,
)


#: Row stride of the generator states, in uint64 words: 128 bytes, so no two seeds' states
#: share a cache line (with 16-byte rows, four threads updating their states on every draw
#: kept stealing one line from each other and two seeds ran barely faster than one).
RNG_STRIDE = 16


def seed_states(seeds) -> np.ndarray:
    """``(K, RNG_STRIDE)`` uint64 rows, one per seed; the xoroshiro128+ state is columns 0 and 1,
    drawn from ``numpy.random.SeedSequence``, the rest is padding against false sharing."""
    out = np.zeros((len(seeds), RNG_STRIDE), dtype=np.uint64)
    for k, s in enumerate(seeds):
        st = np.random.SeedSequence(int(s)).generate_state(2, np.uint64)
        if st[0] == 0 and st[1] == 0:  # the one state xoroshiro cannot leave
            st[1] = np.uint64(1)
        out[k, :2] = st
    return out


# ---------------------------------------------------------------------- random numbers
@_step
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@_step
def next_uniform(state) -> float:
    """Next uniform number in [0, 1) of a xoroshiro128+ generator (53 random bits)."""
    s0 = state[0]
    s1 = state[1]
    result = s0 + s1
    s1 ^= s0
    state[0] = _rotl(s0, 24) ^ s1 ^ (s1 << np.uint64(16))
    state[1] = _rotl(s1, 37)
    return (result >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@_jit
def uniforms(state, n):
    """``n`` uniform numbers from a generator state (a testing aid)."""
    out = np.empty(n)
    for i in range(n):
        out[i] = next_uniform(state)
    return out


# ---------------------------------------------------------------------- model sampling
@_step
def sample_start(init_cum, rng) -> int:
    """A start state from the initial distribution's cumulative sums."""
    u = next_uniform(rng)
    s = np.searchsorted(init_cum, u, side="right")
    if s >= init_cum.shape[0]:
        s = init_cum.shape[0] - 1
    return s


@_step
def sample_next(indptr, indices, cumprob, reward, row, rng):
    """``(s', r)`` drawn from CSR row ``row = s * A + a`` (linear scan: rows are short)."""
    lo = indptr[row]
    hi = indptr[row + 1] - 1
    u = next_uniform(rng)
    k = lo
    while k < hi and u >= cumprob[k]:
        k += 1
    return indices[k], reward[k]


@_step
def choose(kind, params, ep, gstep, q_row, counts_row, scratch, rng) -> int:
    """The exploration strategy's action (kinds as in :mod:`bellmanrl.tabular.exploration`)."""
    t = float(gstep) if params[4] == 1.0 else float(ep)
    par = schedule_value(params, t, 1.0)
    if kind == 0:
        u1 = next_uniform(rng)
        u2 = next_uniform(rng)
        return epsilon_greedy_action(q_row, par, u1, u2)
    if kind == 1:
        return boltzmann_action(q_row, par, next_uniform(rng), scratch)
    return ucb_action(q_row, counts_row, par)


@_step
def behaviour_probs(kind, params, ep, gstep, q_row, out) -> None:
    """Action probabilities of the behaviour policy (Expected SARSA's expectation)."""
    t = float(gstep) if params[4] == 1.0 else float(ep)
    par = schedule_value(params, t, 1.0)
    if kind == 0:
        epsilon_greedy_probs(q_row, par, out)
    elif kind == 1:
        boltzmann_probs(q_row, par, out)
    else:
        epsilon_greedy_probs(q_row, 0.0, out)


@_step
def rate(alpha_params, ep, counts, s, a) -> float:
    """Learning rate of this update of (s, a); counts the visit first."""
    counts[s, a] += 1
    if alpha_params[0] == 0.0:
        return alpha_params[1]
    return schedule_value(alpha_params, float(ep), float(counts[s, a]))



@_step
def model_step(indptr, indices, cumprob, reward, terminal, A, s, a, gstep, rng):
    """One step of the model from ``(s, a)``, counted in ``gstep``: ``(s', r, terminated)``."""
    s2, r = sample_next(indptr, indices, cumprob, reward, s * A + a, rng)
    gstep[0] += 1
    return s2, r, terminal[s2]


@_step
def record(buf_s, buf_a, buf_r, t, s, a, r) -> int:
    """Store step ``t`` of an episode in its buffers; returns the steps stored."""
    buf_s[t] = s
    buf_a[t] = a
    buf_r[t] = r
    return t + 1


@_jit
def first_visits(buf_s, buf_a, A, steps, stamp, ep):
    """Which steps of an episode are first visits of their pair ``s * A + a`` (of their state when ``A == 0``).

    ``stamp[x]`` holds the episode in which ``x`` was last seen: first visits are those not yet
    stamped with ``ep``.
    """
    first = np.empty(steps, dtype=np.bool_)
    for t in range(steps):
        x = buf_s[t] * A + buf_a[t] if A > 0 else buf_s[t]
        first[t] = stamp[x] != ep
        stamp[x] = ep
    return first


# ---------------------------------------------------------------------- control episodes
# One function per algorithm, each the compiled twin of the ``episode`` function of its own
# file (q_learning.py, sarsa.py, ...). Shared arguments: the model's flat arrays and ``A``;
# ``gamma``; ``max_steps`` (time limit: truncation, which bootstraps); the exploration kind and
# its schedule ``expl``; the learning-rate schedule; the episode index ``ep``; the global step
# counter ``gstep`` (a 1-element array); the tables; the visit counts ``N``; scratch rows; the
# generator ``rng``. Each returns ``(undiscounted return, steps)``.


@_step
def q_learning_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                       kind, expl, alpha_params, ep, gstep, Q, Q2, N, scratch, probs, buf_s, buf_a, buf_r, stamp, rng):
    """Q-learning (mirrors ``q_learning.episode``)."""
    s = sample_start(init_cum, rng)
    total = 0.0
    steps = 0
    while True:
        a = choose(kind, expl, ep, gstep[0], Q[s], N[s], scratch, rng)
        s2, r, terminated = model_step(indptr, indices, cumprob, reward, terminal, A, s, a, gstep, rng)
        steps += 1
        total += r
        discount = 0.0 if terminated else gamma
        Q[s, a] = q_learning_update(Q[s, a], r, discount, Q[s2], rate(alpha_params, ep, N, s, a))
        if terminated or steps >= max_steps:
            return total, steps
        s = s2


@_step
def sarsa_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                  kind, expl, alpha_params, ep, gstep, Q, Q2, N, scratch, probs, buf_s, buf_a, buf_r, stamp, rng):
    """SARSA (mirrors ``sarsa.episode``): the next action is drawn before the update."""
    s = sample_start(init_cum, rng)
    a = choose(kind, expl, ep, gstep[0], Q[s], N[s], scratch, rng)
    total = 0.0
    steps = 0
    while True:
        s2, r, terminated = model_step(indptr, indices, cumprob, reward, terminal, A, s, a, gstep, rng)
        steps += 1
        total += r
        if terminated:
            a2 = 0
            q_next = 0.0
        else:
            a2 = choose(kind, expl, ep, gstep[0], Q[s2], N[s2], scratch, rng)
            q_next = Q[s2, a2]
        discount = 0.0 if terminated else gamma
        Q[s, a] = sarsa_update(Q[s, a], r, discount, q_next, rate(alpha_params, ep, N, s, a))
        if terminated or steps >= max_steps:
            return total, steps
        s = s2
        a = a2


@_step
def expected_sarsa_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                           kind, expl, alpha_params, ep, gstep, Q, Q2, N, scratch, probs, buf_s, buf_a, buf_r, stamp, rng):
    """Expected SARSA (mirrors ``expected_sarsa.episode``)."""
    s = sample_start(init_cum, rng)
    total = 0.0
    steps = 0
    while True:
        a = choose(kind, expl, ep, gstep[0], Q[s], N[s], scratch, rng)
        s2, r, terminated = model_step(indptr, indices, cumprob, reward, terminal, A, s, a, gstep, rng)
        steps += 1
        total += r
        if terminated:
            for b in range(A):
                probs[b] = 0.0
        else:
            behaviour_probs(kind, expl, ep, gstep[0], Q[s2], probs)
        discount = 0.0 if terminated else gamma
        Q[s, a] = expected_sarsa_update(Q[s, a], r, discount, Q[s2], probs, rate(alpha_params, ep, N, s, a))
        if terminated or steps >= max_steps:
            return total, steps
        s = s2


@_step
def double_q_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                     kind, expl, alpha_params, ep, gstep, Q, Q2, N, scratch, probs, buf_s, buf_a, buf_r, stamp, rng):
    """Double Q-learning (mirrors ``double_q.episode``): behave on Q + Q2, a coin picks the table."""
    s = sample_start(init_cum, rng)
    total = 0.0
    steps = 0
    while True:
        for b in range(A):
            scratch[b] = Q[s, b] + Q2[s, b]
        a = choose(kind, expl, ep, gstep[0], scratch, N[s], probs, rng)
        s2, r, terminated = model_step(indptr, indices, cumprob, reward, terminal, A, s, a, gstep, rng)
        steps += 1
        total += r
        discount = 0.0 if terminated else gamma
        alpha = rate(alpha_params, ep, N, s, a)
        if next_uniform(rng) < 0.5:
            Q[s, a] = double_q_update(Q[s, a], r, discount, Q[s2], Q2[s2], alpha)
        else:
            Q2[s, a] = double_q_update(Q2[s, a], r, discount, Q2[s2], Q[s2], alpha)
        if terminated or steps >= max_steps:
            return total, steps
        s = s2


@_step
def mc_control_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                       kind, expl, alpha_params, ep, gstep, Q, Q2, N, scratch, probs, buf_s, buf_a, buf_r, stamp, rng):
    """First-visit MC control (mirrors ``mc_control.episode``); buffers hold ``max_steps`` steps."""
    s = sample_start(init_cum, rng)
    s2 = s
    steps = 0
    total = 0.0
    while True:
        a = choose(kind, expl, ep, gstep[0], Q[s], N[s], scratch, rng)
        s2, r, terminated = model_step(indptr, indices, cumprob, reward, terminal, A, s, a, gstep, rng)
        steps = record(buf_s, buf_a, buf_r, steps, s, a, r)
        total += r
        if terminated or steps >= max_steps:
            break
        s = s2
    tail = 0.0
    if not terminal[s2]:  # truncated: bootstrap from the behaviour policy's value of the last state
        behaviour_probs(kind, expl, ep, gstep[0], Q[s2], probs)
        tail = expected_value(Q[s2], probs)
    first_visit_q_backup(buf_s, buf_a, buf_r, steps, tail, gamma, A, alpha_params, ep, Q, N, stamp)
    return total, steps


@_jit
def first_visit_q_backup(buf_s, buf_a, buf_r, steps, tail, gamma, A, alpha_params, ep, Q, N, stamp) -> None:
    """Monte Carlo's end of episode: move each pair's first visit toward the return that followed it.

    ``stamp`` as in :func:`first_visits`; ``tail`` is the value the return bootstraps from (0 after
    a terminal state).
    """
    first = first_visits(buf_s, buf_a, A, steps, stamp, ep)
    g = tail
    for t in range(steps - 1, -1, -1):
        g = buf_r[t] + gamma * g
        if first[t]:
            st = buf_s[t]
            at = buf_a[t]
            Q[st, at] = mc_update(Q[st, at], g, rate(alpha_params, ep, N, st, at))


@_step
def mc_exploring_starts_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                                kind, expl, alpha_params, ep, gstep, Q, Q2, N, scratch, probs, buf_s, buf_a, buf_r,
                                stamp, rng):
    """Monte Carlo ES (mirrors ``mc_exploring_starts.episode``): a uniform non-terminal start state and a
    uniform first action, then the greedy policy (exact ties broken at random); first-visit updates."""
    S = Q.shape[0]
    s = min(int(next_uniform(rng) * S), S - 1)
    while terminal[s]:  # rejection: uniform over the non-terminal states
        s = min(int(next_uniform(rng) * S), S - 1)
    a = min(int(next_uniform(rng) * A), A - 1)
    s2 = s
    steps = 0
    total = 0.0
    while True:
        s2, r, terminated = model_step(indptr, indices, cumprob, reward, terminal, A, s, a, gstep, rng)
        steps = record(buf_s, buf_a, buf_r, steps, s, a, r)
        total += r
        if terminated or steps >= max_steps:
            break
        s = s2
        a = greedy_action(Q[s], next_uniform(rng))
    tail = 0.0 if terminal[s2] else row_max(Q[s2])  # truncated: the greedy policy's value of the last state
    first_visit_q_backup(buf_s, buf_a, buf_r, steps, tail, gamma, A, alpha_params, ep, Q, N, stamp)
    return total, steps

# ---------------------------------------------------------------------- n-step SARSA (own kernel)
@_step
def n_step_sarsa_episode(
    indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps, n,
    kind, expl, alpha_params, ep, gstep, Q, N, scratch, buf_s, buf_a, buf_r, rng,
):
    """One episode of n-step SARSA (mirrors ``n_step.episode``); buffers hold max_steps + 1 entries."""
    s = sample_start(init_cum, rng)
    buf_s[0] = s
    buf_a[0] = choose(kind, expl, ep, gstep[0], Q[s], N[s], scratch, rng)
    T = -1
    terminated = False
    t = 0
    total = 0.0
    while True:
        if T < 0:
            st = buf_s[t]
            s2, r = sample_next(indptr, indices, cumprob, reward, st * A + buf_a[t], rng)
            gstep[0] += 1
            buf_r[t] = r
            total += r
            if terminal[s2]:
                terminated = True
                T = t + 1
            else:
                buf_s[t + 1] = s2
                buf_a[t + 1] = choose(kind, expl, ep, gstep[0], Q[s2], N[s2], scratch, rng)
                if t + 1 >= max_steps:
                    T = t + 1
        tau = t - n + 1
        if tau >= 0:
            stop = tau + n
            if T >= 0 and T < stop:
                stop = T
            boot = 0.0
            if T < 0 or tau + n < T or not terminated:
                boot = Q[buf_s[stop], buf_a[stop]]
            g = n_step_return(buf_r, tau, stop, gamma, boot)
            sa = buf_s[tau]
            aa = buf_a[tau]
            Q[sa, aa] = move_toward(Q[sa, aa], g, rate(alpha_params, ep, N, sa, aa))
        if T >= 0 and tau == T - 1:
            return total, T
        t += 1


# ---------------------------------------------------------------------- SARSA(lambda) (own kernel)
@_step
def sarsa_lambda_episode(
    indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps, lam, replacing,
    kind, expl, alpha_params, ep, gstep, Q, N, E, active, scratch, rng,
):
    """One episode of SARSA(lambda) (mirrors ``sarsa_lambda.episode``).

    ``E`` is the ``(S, A)`` trace table (all zero between episodes); ``active`` lists the flat
    indices ``s * A + a`` with a non-zero trace, so a step costs O(active pairs), not O(S A).
    """
    n_active = 0
    s = sample_start(init_cum, rng)
    a = choose(kind, expl, ep, gstep[0], Q[s], N[s], scratch, rng)
    total = 0.0
    steps = 0
    decay = gamma * lam
    while True:
        s2, r, terminated = model_step(indptr, indices, cumprob, reward, terminal, A, s, a, gstep, rng)
        steps += 1
        total += r
        truncated = (not terminated) and steps >= max_steps
        if terminated:
            a2 = 0
            q_next = 0.0
        else:
            a2 = choose(kind, expl, ep, gstep[0], Q[s2], N[s2], scratch, rng)
            q_next = Q[s2, a2]
        discount = 0.0 if terminated else gamma
        delta = r + discount * q_next - Q[s, a]
        alpha = rate(alpha_params, ep, N, s, a)
        if E[s, a] == 0.0:
            active[n_active] = s * A + a
            n_active += 1
        if replacing:
            E[s, a] = 1.0
        else:
            E[s, a] += 1.0
        j = 0
        for i in range(n_active):
            x = active[i]
            si = x // A
            ai = x - si * A
            Q[si, ai] += alpha * delta * E[si, ai]
            E[si, ai] *= decay
            if E[si, ai] < 1e-12:
                E[si, ai] = 0.0
            else:
                active[j] = x
                j += 1
        n_active = j
        if terminated or truncated:
            break
        s = s2
        a = a2
    for i in range(n_active):  # clear the traces for the next episode
        x = active[i]
        E[x // A, x - (x // A) * A] = 0.0
    return total, steps


# ---------------------------------------------------------------------- prediction episodes
@_jit
def prediction_episode(
    algo, indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
    policy_cum, alpha_params, ep, V, NV, buf_s, buf_r, stamp, rng,
):
    """One episode of TD(0) or MC prediction under a fixed policy; returns (return, steps)."""
    s = sample_start(init_cum, rng)
    s2 = s
    total = 0.0
    steps = 0
    while True:
        s2, r = _policy_step(indptr, indices, cumprob, reward, policy_cum, A, s, rng)
        steps += 1
        total += r
        terminated = terminal[s2]
        truncated = (not terminated) and steps >= max_steps
        if algo == CODE_TD0:
            discount = 0.0 if terminated else gamma
            V[s] = td0_update(V[s], r, discount, V[s2], _v_rate(alpha_params, ep, NV, s))
        else:
            buf_s[steps - 1] = s
            buf_r[steps - 1] = r
        if terminated or truncated:
            break
        s = s2
    if algo != CODE_TD0:
        g = 0.0 if terminal[s2] else V[s2]
        first_only = algo == CODE_MC_FIRST_VISIT
        first = first_visits(buf_s, buf_s, 0, steps, stamp, ep)
        for t in range(steps - 1, -1, -1):
            g = buf_r[t] + gamma * g
            if first[t] or not first_only:
                st = buf_s[t]
                V[st] = mc_update(V[st], g, _v_rate(alpha_params, ep, NV, st))
    return total, steps


# ---------------------------------------------------------------------- off-policy Monte Carlo (own kernels)
@_step
def _draw(cum_row, A, rng) -> int:
    """An action from a row of cumulative probabilities."""
    u = next_uniform(rng)
    a = 0
    while a < A - 1 and u >= cum_row[a]:
        a += 1
    return a


@_jit
def off_policy_prediction_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                                  target, behaviour_cum, behaviour, ordinary, ep, V, C, N, buf_s, buf_a, buf_r,
                                  stamp, rng):
    """Off-policy first-visit MC prediction of v_pi from behaviour b (mirrors ``off_policy_mc.prediction_episode``)."""
    s = sample_start(init_cum, rng)
    s2 = s
    steps = 0
    total = 0.0
    while True:
        a = _draw(behaviour_cum[s], A, rng)
        s2, r = sample_next(indptr, indices, cumprob, reward, s * A + a, rng)
        steps = record(buf_s, buf_a, buf_r, steps, s, a, r)
        total += r
        if terminal[s2] or steps >= max_steps:
            break
        s = s2
    first = first_visits(buf_s, buf_s, 0, steps, stamp, ep)
    g = 0.0 if terminal[s2] else V[s2]
    w = 1.0
    for t in range(steps - 1, -1, -1):
        st = buf_s[t]
        at = buf_a[t]
        g = buf_r[t] + gamma * g
        w *= target[st, at] / behaviour[st, at]
        if first[t]:
            importance_sampling_backup(V, C, N, st, g, w, ordinary)
    return total, steps


@_step
def off_policy_control_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps, epsilon,
                               ordinary, Q, C, N, probs, buf_s, buf_a, buf_r, buf_b, rng):
    """Off-policy every-visit MC control (mirrors ``off_policy_mc.control_episode``): behave epsilon-greedy on
    Q, learn the greedy policy; the backward pass stops at the first action the greedy policy would not take."""
    s = sample_start(init_cum, rng)
    s2 = s
    steps = 0
    total = 0.0
    while True:
        a = epsilon_greedy_action(Q[s], epsilon, next_uniform(rng), next_uniform(rng))
        epsilon_greedy_probs(Q[s], epsilon, probs)
        buf_b[steps] = probs[a]  # b(a|s) of the policy that acted
        s2, r = sample_next(indptr, indices, cumprob, reward, s * A + a, rng)
        steps = record(buf_s, buf_a, buf_r, steps, s, a, r)
        total += r
        if terminal[s2] or steps >= max_steps:
            break
        s = s2
    g = 0.0 if terminal[s2] else row_max(Q[s2])
    w = 1.0
    for t in range(steps - 1, -1, -1):
        st = buf_s[t]
        at = buf_a[t]
        g = buf_r[t] + gamma * g
        b_prob = buf_b[t]
        if ordinary:
            N[st, at] += 1
            Q[st, at] = ordinary_is_update(Q[st, at], N[st, at], g, w)
        else:
            Q[st, at], C[st, at] = weighted_is_update(Q[st, at], C[st, at], g, w)
        if at != row_argmax(Q[st]):
            if not ordinary:
                break
            w = 0.0
        w /= b_prob
    return total, steps


# ---------------------------------------------------------------------- n-step TD and TD(lambda) prediction
@_step
def _policy_step(indptr, indices, cumprob, reward, policy_cum, A, s, rng):
    """``(s', r)`` after the action the fixed policy draws in ``s``."""
    return sample_next(indptr, indices, cumprob, reward, s * A + _draw(policy_cum[s], A, rng), rng)


@_step
def _v_rate(alpha_params, ep, NV, s) -> float:
    """Learning rate of this update of state ``s`` (:func:`rate` for a state-value table)."""
    NV[s] += 1
    if alpha_params[0] == 0.0:
        return alpha_params[1]
    return schedule_value(alpha_params, float(ep), float(NV[s]))


@_step
def n_step_td_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps, n, policy_cum,
                      alpha_params, ep, V, NV, buf_s, buf_r, rng):
    """n-step TD prediction (mirrors ``td_prediction.n_step_episode``); buffers hold max_steps + 1 entries."""
    buf_s[0] = sample_start(init_cum, rng)
    T = -1
    terminated = False
    t = 0
    total = 0.0
    while True:
        if T < 0:
            s2, r = _policy_step(indptr, indices, cumprob, reward, policy_cum, A, buf_s[t], rng)
            buf_r[t] = r
            total += r
            buf_s[t + 1] = s2
            if terminal[s2]:
                terminated = True
                T = t + 1
            elif t + 1 >= max_steps:
                T = t + 1
        tau = t - n + 1
        if tau >= 0:
            stop = tau + n
            if T >= 0 and T < stop:
                stop = T
            boot = 0.0
            if T < 0 or tau + n < T or not terminated:
                boot = V[buf_s[stop]]
            g = n_step_return(buf_r, tau, stop, gamma, boot)
            st = buf_s[tau]
            V[st] = move_toward(V[st], g, _v_rate(alpha_params, ep, NV, st))
        if T >= 0 and tau == T - 1:
            return total, T
        t += 1


@_jit
def td_lambda_offline_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps, lam,
                              policy_cum, alpha_params, ep, V, NV, buf_s, buf_r, rng):
    """Offline lambda-return algorithm (mirrors ``td_prediction.lambda_return_episode``)."""
    s = sample_start(init_cum, rng)
    steps = 0
    total = 0.0
    while True:
        s2, r = _policy_step(indptr, indices, cumprob, reward, policy_cum, A, s, rng)
        buf_s[steps] = s
        buf_r[steps] = r
        steps += 1
        total += r
        buf_s[steps] = s2
        if terminal[s2] or steps >= max_steps:
            break
        s = s2
    boot = 0.0 if terminal[s2] else V[s2]
    next_values = np.empty(steps)
    for t in range(steps):
        next_values[t] = V[buf_s[t + 1]]
    targets = np.empty(steps)
    lambda_returns_into(buf_r, next_values, steps, gamma, lam, boot, targets)
    for t in range(steps):
        st = buf_s[t]
        V[st] = move_toward(V[st], targets[t], _v_rate(alpha_params, ep, NV, st))
    return total, steps


@_step
def td_lambda_online_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps, lam,
                             replacing, policy_cum, alpha_params, ep, V, NV, E, active, rng):
    """TD(lambda) with eligibility traces (mirrors ``td_prediction.td_lambda_online_episode``)."""
    s = sample_start(init_cum, rng)
    steps = 0
    total = 0.0
    n_active = 0
    decay = gamma * lam
    while True:
        s2, r = _policy_step(indptr, indices, cumprob, reward, policy_cum, A, s, rng)
        steps += 1
        total += r
        terminated = terminal[s2]
        discount = 0.0 if terminated else gamma
        delta = r + discount * V[s2] - V[s]
        alpha = _v_rate(alpha_params, ep, NV, s)
        if E[s] == 0.0:
            active[n_active] = s
            n_active += 1
        E[s] = trace_bump(E[s], replacing)
        j = 0
        for i in range(n_active):
            x = active[i]
            V[x] += alpha * delta * E[x]
            E[x] *= decay
            if E[x] < 1e-12:
                E[x] = 0.0
            else:
                active[j] = x
                j += 1
        n_active = j
        if terminated or steps >= max_steps:
            break
        s = s2
    for i in range(n_active):
        E[active[i]] = 0.0
    return total, steps


# ---------------------------------------------------------------------- Dyna-Q and Dyna-Q+ (own kernel)
@_step
def dyna_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps, planning_steps, plus,
                 kappa, kind, expl, alpha_params, ep, gstep, Q, N, scratch, model_s2, model_r, model_term, pairs,
                 n_pairs, last_tried, seen, rng):
    """One episode of Dyna-Q / Dyna-Q+ (mirrors ``dyna._episode``). The learned model lives in flat arrays
    indexed by ``s * A + a`` (``model_s2 = -1``: never tried); ``pairs[:n_pairs[0]]`` lists the tried pairs."""
    s = sample_start(init_cum, rng)
    total = 0.0
    steps = 0
    while True:
        if plus and not seen[s]:  # untried actions of a new state: "back to s with reward 0"
            seen[s] = True
            for b in range(A):
                x = s * A + b
                if model_s2[x] < 0:
                    model_s2[x] = s
                    model_r[x] = 0.0
                    model_term[x] = False
                    pairs[n_pairs[0]] = x
                    n_pairs[0] += 1
                    last_tried[x] = 0
        a = choose(kind, expl, ep, gstep[0], Q[s], N[s], scratch, rng)
        s2, r, terminated = model_step(indptr, indices, cumprob, reward, terminal, A, s, a, gstep, rng)
        steps += 1
        total += r
        Q[s, a] = q_learning_update(Q[s, a], r, 0.0 if terminated else gamma, Q[s2], rate(alpha_params, ep, N, s, a))
        x = s * A + a
        if model_s2[x] < 0:
            pairs[n_pairs[0]] = x
            n_pairs[0] += 1
        model_s2[x] = s2
        model_r[x] = r
        model_term[x] = terminated
        last_tried[x] = gstep[0]
        for _ in range(planning_steps):
            y = pairs[min(int(next_uniform(rng) * n_pairs[0]), n_pairs[0] - 1)]
            ps = y // A
            pa = y - ps * A
            bonus = kappa * np.sqrt(float(gstep[0] - last_tried[y])) if plus else 0.0
            Q[ps, pa] = q_learning_update(Q[ps, pa], model_r[y] + bonus, 0.0 if model_term[y] else gamma,
                                          Q[model_s2[y]], rate(alpha_params, ep, N, ps, pa))
        if terminated or steps >= max_steps:
            return total, steps
        s = s2


# ---------------------------------------------------------------------- prioritized sweeping (own kernel)
@_step
def _heap_push(heap_p, heap_x, size, p, x) -> int:
    """Push ``(p, x)`` on a binary max-heap held in two arrays; returns the new size."""
    i = size
    heap_p[i] = p
    heap_x[i] = x
    while i > 0:
        parent = (i - 1) // 2
        if heap_p[parent] >= heap_p[i]:
            break
        heap_p[parent], heap_p[i] = heap_p[i], heap_p[parent]
        heap_x[parent], heap_x[i] = heap_x[i], heap_x[parent]
        i = parent
    return size + 1


@_step
def _heap_pop(heap_p, heap_x, size):
    """Remove the top of the max-heap: ``(p, x, new size)``."""
    p, x = heap_p[0], heap_x[0]
    size -= 1
    heap_p[0], heap_x[0] = heap_p[size], heap_x[size]
    i = 0
    while True:
        left, right, top = 2 * i + 1, 2 * i + 2, i
        if left < size and heap_p[left] > heap_p[top]:
            top = left
        if right < size and heap_p[right] > heap_p[top]:
            top = right
        if top == i:
            break
        heap_p[top], heap_p[i] = heap_p[i], heap_p[top]
        heap_x[top], heap_x[i] = heap_x[i], heap_x[top]
        i = top
    return p, x, size


@_step
def _queue(heap_p, heap_x, size, best, x, p) -> int:
    """Queue pair ``x`` with priority ``p`` unless it is queued higher already (stale entries are skipped
    when popped); a full heap is rebuilt from ``best``, the one live priority of each queued pair."""
    if p <= best[x]:
        return size
    best[x] = p
    if size == heap_p.shape[0]:
        size = 0
        for y in range(best.shape[0]):
            if best[y] >= 0.0:
                size = _heap_push(heap_p, heap_x, size, best[y], y)
        return size
    return _heap_push(heap_p, heap_x, size, p, x)


@_step
def prioritized_sweeping_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                                 planning_steps, theta, kind, expl, alpha_params, ep, gstep, Q, N, scratch, model_s2,
                                 model_r, model_term, pred_head, pred_next, pred_item, n_pred, heap_p, heap_x, heap_n,
                                 best, rng):
    """One episode of prioritized sweeping (mirrors ``prioritized_sweeping.episode``). Predecessors of each
    state are linked lists (``pred_head[s]``, ``pred_next``, ``pred_item``)."""
    s = sample_start(init_cum, rng)
    total = 0.0
    steps = 0
    while True:
        a = choose(kind, expl, ep, gstep[0], Q[s], N[s], scratch, rng)
        s2, r, terminated = model_step(indptr, indices, cumprob, reward, terminal, A, s, a, gstep, rng)
        steps += 1
        total += r
        x = s * A + a
        model_s2[x] = s2
        model_r[x] = r
        model_term[x] = terminated
        k = pred_head[s2]  # record (s, a) as a predecessor of s2, once
        while k >= 0 and pred_item[k] != x:
            k = pred_next[k]
        if k < 0:
            pred_item[n_pred[0]] = x
            pred_next[n_pred[0]] = pred_head[s2]
            pred_head[s2] = n_pred[0]
            n_pred[0] += 1
        p = abs(r + (0.0 if terminated else gamma) * row_max(Q[s2]) - Q[s, a])
        if p > theta:
            heap_n[0] = _queue(heap_p, heap_x, heap_n[0], best, x, p)
        for _ in range(planning_steps):
            y = -1
            while heap_n[0] > 0:
                py, cand, heap_n[0] = _heap_pop(heap_p, heap_x, heap_n[0])
                if best[cand] == py:
                    best[cand] = -1.0
                    y = cand
                    break
            if y < 0:
                break
            ps = y // A
            pa = y - ps * A
            target = model_r[y] + (0.0 if model_term[y] else gamma) * row_max(Q[model_s2[y]])
            Q[ps, pa] = move_toward(Q[ps, pa], target, rate(alpha_params, ep, N, ps, pa))
            k = pred_head[ps]
            while k >= 0:
                z = pred_item[k]
                zs = z // A
                bp = abs(model_r[z] + (0.0 if model_term[z] else gamma) * row_max(Q[ps]) - Q[zs, z - zs * A])
                if bp > theta:
                    heap_n[0] = _queue(heap_p, heap_x, heap_n[0], best, z, bp)
                k = pred_next[k]
        if terminated or steps >= max_steps:
            return total, steps
        s = s2


# ---------------------------------------------------------------------- the seed loop (one template)
class KernelParams(NamedTuple):
    """What a run's seed loops read besides the model, the tables and the generators.

    Every algorithm gets the same record; the fields it does not use hold any value (build it
    with :func:`kernel_params`, which fixes their types so that one compiled loop serves every run).
    """

    #: Discount, episodes per seed, time limit (truncation) and tracking period (0: none).
    gamma: float
    episodes: int
    max_steps: int
    snap_every: int
    #: Exploration kind and its schedule (control); the learning-rate schedule.
    kind: int
    expl: np.ndarray
    alpha_params: np.ndarray
    #: n-step length; lambda and replacing traces; planning steps, Dyna-Q+'s kappa, sweeping's theta.
    n: int
    lam: float
    replacing: bool
    planning_steps: int
    kappa: float
    theta: float
    #: Off-policy Monte Carlo: behaviour epsilon (control), ordinary importance sampling or weighted.
    epsilon: float
    ordinary: bool
    #: Prediction: the evaluated policy's cumulative rows; off-policy: target and behaviour
    #: probabilities and the behaviour's cumulative rows (all ``(S, A)``).
    policy_cum: np.ndarray
    target: np.ndarray
    behaviour: np.ndarray
    behaviour_cum: np.ndarray


def kernel_params(gamma, episodes, max_steps, snap_every, *, kind=0, expl=None, alpha_params=None, n=1, lam=0.0,
                  replacing=False, planning_steps=0, kappa=0.0, theta=0.0, epsilon=0.0, ordinary=False,
                  policy_cum=None, target=None, behaviour=None) -> KernelParams:
    """A :class:`KernelParams` with every field at its compiled type (unused arrays: ``(1, 1)`` zeros)."""

    def arr(x, ndim):
        return np.zeros((1,) * ndim) if x is None else np.ascontiguousarray(x, dtype=np.float64)

    behaviour = arr(behaviour, 2)
    return KernelParams(float(gamma), int(episodes), int(max_steps), int(snap_every), int(kind), arr(expl, 1),
                        arr(alpha_params, 1), int(n), float(lam), bool(replacing), int(planning_steps), float(kappa),
                        float(theta), float(epsilon), bool(ordinary), arr(policy_cum, 2), arr(target, 2), behaviour,
                        np.cumsum(behaviour, axis=1))


@_jit
def _snapshot(snaps, ep, snap_every, T, T2, double):
    """Copy the table into ``snaps`` after every ``snap_every``-th episode (Double Q: the mean table)."""
    if snap_every > 0 and (ep + 1) % snap_every == 0:
        k = (ep + 1) // snap_every - 1
        if double:
            snaps[k] = 0.5 * (T + T2)
        else:
            snaps[k] = T


@_jit
def _workspace(code, T, A, max_steps, n_links):
    """One seed's working arrays: what algorithm ``code`` uses at its size, the rest at size 1."""
    S = T.shape[0]
    episodic = code in (CODE_MC_CONTROL, CODE_MC_EXPLORING_STARTS, CODE_MC_FIRST_VISIT, CODE_MC_EVERY_VISIT,
                        CODE_OFF_POLICY_MC_PREDICTION, CODE_OFF_POLICY_MC, CODE_N_STEP_SARSA, CODE_N_STEP_TD,
                        CODE_TD_LAMBDA)
    planning = code in (CODE_DYNA_Q, CODE_DYNA_Q_PLUS, CODE_PRIORITIZED_SWEEPING)
    traces = code in (CODE_SARSA_LAMBDA, CODE_TD_LAMBDA_ONLINE)
    cap = max_steps + 1 if episodic else 1  # episode buffers
    n_pairs_max = S * A if planning else 1  # Dyna and prioritized sweeping: the learned model, flat over (s, a)
    n_links = n_links if planning else 1  # (s, a) -> s' predecessor links: at most the model's transitions
    # importance-sampling weights and eligibility traces: the table's shape where used, one row otherwise
    off_policy = code in (CODE_OFF_POLICY_MC, CODE_OFF_POLICY_MC_PREDICTION)
    return (np.zeros(T.shape, dtype=np.int64),  # N: visit counts of the table's entries
            np.zeros(T.shape) if off_policy else np.zeros_like(T[:1]),  # C
            np.zeros(T.shape) if traces else np.zeros_like(T[:1]),  # E
            np.empty(T.size if traces else 1, dtype=np.int64),  # active: entries with a non-zero trace
            np.empty(A), np.empty(A),  # scratch, probs
            np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64), np.empty(cap), np.empty(cap),  # s, a, r, b
            np.full(T.size if episodic else 1, -1, dtype=np.int64),  # stamp: episode of the last visit
            np.zeros(1, dtype=np.int64),  # gstep
            np.full(n_pairs_max, -1, dtype=np.int64), np.zeros(n_pairs_max),  # model_s2, model_r
            np.zeros(n_pairs_max, dtype=np.bool_),  # model_term
            np.empty(n_pairs_max, dtype=np.int64), np.zeros(1, dtype=np.int64),  # pairs, n_pairs
            np.zeros(n_pairs_max, dtype=np.int64), np.zeros(S if planning else 1, dtype=np.bool_),  # last_tried, seen
            np.full(S if planning else 1, -1, dtype=np.int64),  # pred_head
            np.empty(n_links, dtype=np.int64), np.empty(n_links, dtype=np.int64),  # pred_next, pred_item
            np.zeros(1, dtype=np.int64),  # n_pred
            np.empty(4 * n_pairs_max + 16), np.empty(4 * n_pairs_max + 16, dtype=np.int64),  # heap_p, heap_x
            np.zeros(1, dtype=np.int64), np.full(n_pairs_max, -1.0))  # heap_n, best


def _seed_loop(code: int):
    """The compiled loop over one seed's episodes for algorithm ``code``.

    Numba reads ``code`` as a constant and drops the branches of the other algorithms before
    typing, so each algorithm compiles (and caches to disk: its ``code`` is part of the cache
    key) only its own episode; a loop taking the episode function as an argument would not cache.
    ``T`` is the ``(S, A)`` action-value table (control) or the ``(S,)`` state values
    (prediction); ``T2`` is Double Q's second table (any table of ``T``'s shape otherwise).
    """

    @_jit
    def seed_loop(model, p, rng, T, T2, returns, lengths, snaps):
        indptr, indices, cumprob, reward, terminal, init_cum, A = model
        gamma, max_steps, kind, expl, alpha_params = p.gamma, p.max_steps, p.kind, p.expl, p.alpha_params
        n, lam, replacing, planning_steps, kappa, theta = p.n, p.lam, p.replacing, p.planning_steps, p.kappa, p.theta
        epsilon, ordinary, policy_cum, target, behaviour = p.epsilon, p.ordinary, p.policy_cum, p.target, p.behaviour
        behaviour_cum, snap_every = p.behaviour_cum, p.snap_every
        (N, C, E, active, scratch, probs, buf_s, buf_a, buf_r, buf_b, stamp, gstep, model_s2, model_r, model_term,
         pairs, n_pairs, last_tried, seen, pred_head, pred_next, pred_item, n_pred, heap_p, heap_x, heap_n,
         best) = _workspace(code, T, A, max_steps, indices.shape[0])
        for ep in range(p.episodes):
            if code == CODE_Q_LEARNING:
                g, m = q_learning_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                                          kind, expl, alpha_params, ep, gstep, T, T2, N, scratch, probs, buf_s, buf_a,
                                          buf_r, stamp, rng)
            elif code == CODE_SARSA:
                g, m = sarsa_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps, kind,
                                     expl, alpha_params, ep, gstep, T, T2, N, scratch, probs, buf_s, buf_a, buf_r,
                                     stamp, rng)
            elif code == CODE_EXPECTED_SARSA:
                g, m = expected_sarsa_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma,
                                              max_steps, kind, expl, alpha_params, ep, gstep, T, T2, N, scratch,
                                              probs, buf_s, buf_a, buf_r, stamp, rng)
            elif code == CODE_DOUBLE_Q:
                g, m = double_q_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                                        kind, expl, alpha_params, ep, gstep, T, T2, N, scratch, probs, buf_s, buf_a,
                                        buf_r, stamp, rng)
            elif code == CODE_MC_CONTROL:
                g, m = mc_control_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                                          kind, expl, alpha_params, ep, gstep, T, T2, N, scratch, probs, buf_s, buf_a,
                                          buf_r, stamp, rng)
            elif code == CODE_MC_EXPLORING_STARTS:
                g, m = mc_exploring_starts_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma,
                                                   max_steps, kind, expl, alpha_params, ep, gstep, T, T2, N, scratch,
                                                   probs, buf_s, buf_a, buf_r, stamp, rng)
            elif code == CODE_N_STEP_SARSA:
                g, m = n_step_sarsa_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                                            n, kind, expl, alpha_params, ep, gstep, T, N, scratch, buf_s, buf_a,
                                            buf_r, rng)
            elif code == CODE_SARSA_LAMBDA:
                g, m = sarsa_lambda_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                                            lam, replacing, kind, expl, alpha_params, ep, gstep, T, N,
                                            E, active, scratch, rng)
            elif code == CODE_DYNA_Q or code == CODE_DYNA_Q_PLUS:
                g, m = dyna_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                                    planning_steps, code == CODE_DYNA_Q_PLUS, kappa, kind, expl, alpha_params, ep,
                                    gstep, T, N, scratch, model_s2, model_r, model_term, pairs, n_pairs, last_tried,
                                    seen, rng)
            elif code == CODE_PRIORITIZED_SWEEPING:
                g, m = prioritized_sweeping_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma,
                                                    max_steps, planning_steps, theta, kind, expl, alpha_params,
                                                    ep, gstep, T, N, scratch, model_s2, model_r, model_term,
                                                    pred_head, pred_next, pred_item, n_pred, heap_p, heap_x, heap_n,
                                                    best, rng)
            elif code == CODE_OFF_POLICY_MC:
                g, m = off_policy_control_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma,
                                                  max_steps, epsilon, ordinary, T, C, N, probs,
                                                  buf_s, buf_a, buf_r, buf_b, rng)
            elif code == CODE_OFF_POLICY_MC_PREDICTION:
                g, m = off_policy_prediction_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma,
                                                     max_steps, target, behaviour_cum, behaviour, ordinary,
                                                     ep, T, C, N, buf_s, buf_a, buf_r, stamp, rng)
            elif code == CODE_N_STEP_TD:
                g, m = n_step_td_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma, max_steps,
                                         n, policy_cum, alpha_params, ep, T, N, buf_s, buf_r, rng)
            elif code == CODE_TD_LAMBDA:
                g, m = td_lambda_offline_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma,
                                                 max_steps, lam, policy_cum, alpha_params, ep, T, N, buf_s, buf_r,
                                                 rng)
            elif code == CODE_TD_LAMBDA_ONLINE:
                g, m = td_lambda_online_episode(indptr, indices, cumprob, reward, terminal, init_cum, A, gamma,
                                                max_steps, lam, replacing, policy_cum, alpha_params, ep, T, N,
                                                E, active, rng)
            else:  # TD(0), first- and every-visit MC prediction
                g, m = prediction_episode(code, indptr, indices, cumprob, reward, terminal, init_cum, A, gamma,
                                          max_steps, policy_cum, alpha_params, ep, T, N, buf_s, buf_r, stamp, rng)
            returns[ep] = g
            lengths[ep] = m
            _snapshot(snaps, ep, snap_every, T, T2, code == CODE_DOUBLE_Q)

    return seed_loop


_SEED_LOOPS = {code: _seed_loop(code) for code in range(CODE_PRIORITIZED_SWEEPING + 1)}


def default_threads() -> int:
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _map_seeds(one, K: int, threads: int | None) -> None:
    n = min(K, threads or default_threads())
    if n <= 1:
        for k in range(K):
            one(k)
        return
    with ThreadPoolExecutor(max_workers=n) as pool:
        for _ in pool.map(one, range(K)):  # drained, so that a seed's exception is raised here
            pass


def run_seeds(code, arrays, params: KernelParams, rng_states, T, T2, returns, lengths, snaps, threads=None) -> None:
    """Run ``K = len(rng_states)`` independent seeds of algorithm ``code``, in parallel threads.

    ``arrays``: the model's :class:`~bellmanrl.mdp.model.SamplingArrays`. ``T, T2``: ``(K, S, A)``
    action values (control; ``T2`` is Double Q's second table, any same-shaped array otherwise)
    or ``(K, S)`` state values (prediction), initialized by the caller and updated in place;
    ``returns, lengths``: ``(K, episodes)``; ``snaps``: ``(K, n_snap) + T.shape[1:]`` copies of
    the table every ``params.snap_every`` episodes. The compiled per-seed loop releases the GIL,
    so seeds run on all cores at once; each seed's result is independent of the thread count.
    """
    seed_loop = _SEED_LOOPS[int(code)]
    model = (arrays.indptr, arrays.indices, arrays.cumprob, arrays.reward, arrays.terminal, arrays.initial_cumprob,
             int(arrays.n_actions))

    def one(k: int) -> None:
        seed_loop(model, params, rng_states[k], T[k], T2[k], returns[k], lengths[k], snaps[k])

    _map_seeds(one, rng_states.shape[0], threads)
