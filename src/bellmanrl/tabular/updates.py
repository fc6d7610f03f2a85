"""The update rules of tabular learning as small pure functions.

Every function takes plain numbers (and, where a rule needs a row of action values, any
indexable sequence: a list, a tuple or a NumPy array) and returns the new estimate. They
hold no state and draw no random numbers, so each is tested on hand-computed numbers, and
the compiled kernels of :mod:`bellmanrl.tabular.kernels` compile these very functions with
Numba: both execution paths apply the same formulas.

Terminal versus truncated
-------------------------
Each bootstrapping rule takes ``discount_t``: ``gamma`` after an ordinary step *and after a
time-limit truncation* (the state reached still has a future), ``0`` after a step into a
terminal state (it has none). Callers compute ``discount_t = 0.0 if terminated else gamma``
and never fold ``truncated`` into it.
"""

from __future__ import annotations

from numba.extending import register_jitable


@register_jitable
def td_target(r_t: float, discount_t: float, v_t: float) -> float:
    """One-step TD target ``r_t + discount_t * v_t`` (Sutton & Barto eq. 6.2)."""
    return r_t + discount_t * v_t


@register_jitable
def move_toward(estimate: float, target: float, alpha: float) -> float:
    """The incremental update ``estimate + alpha * (target - estimate)`` (Sutton & Barto eq. 2.4)."""
    return estimate + alpha * (target - estimate)


@register_jitable
def row_max(q_row) -> float:
    """``max_a q_row[a]`` written as a loop (so Numba and plain lists both work)."""
    best = q_row[0]
    for a in range(1, len(q_row)):
        if q_row[a] > best:
            best = q_row[a]
    return best


@register_jitable
def row_argmax(q_row) -> int:
    """``argmax_a q_row[a]`` with the lowest index winning ties (the package's tie rule)."""
    best_a = 0
    best = q_row[0]
    for a in range(1, len(q_row)):
        if q_row[a] > best:
            best = q_row[a]
            best_a = a
    return best_a


@register_jitable
def td0_update(v_tm1: float, r_t: float, discount_t: float, v_t: float, alpha: float) -> float:
    """TD(0) prediction: ``V(s) <- V(s) + alpha [r + discount V(s') - V(s)]`` (Sutton & Barto eq. 6.2)."""
    return move_toward(v_tm1, td_target(r_t, discount_t, v_t), alpha)


@register_jitable
def sarsa_update(q_tm1: float, r_t: float, discount_t: float, q_t: float, alpha: float) -> float:
    """SARSA: ``Q(s,a) <- Q(s,a) + alpha [r + discount Q(s',a') - Q(s,a)]`` (Sutton & Barto eq. 6.7).

    ``q_t`` is the value of the action actually chosen next, ``Q(s', a')``.
    """
    return move_toward(q_tm1, td_target(r_t, discount_t, q_t), alpha)


@register_jitable
def q_learning_update(q_tm1: float, r_t: float, discount_t: float, q_t_row, alpha: float) -> float:
    """Q-learning: ``Q(s,a) <- Q(s,a) + alpha [r + discount max_a' Q(s',a') - Q(s,a)]`` (S&B eq. 6.8)."""
    return move_toward(q_tm1, td_target(r_t, discount_t, row_max(q_t_row)), alpha)


@register_jitable
def expected_value(q_row, probs) -> float:
    """``sum_a pi(a|s) Q(s, a)``."""
    total = 0.0
    for a in range(len(q_row)):
        total += probs[a] * q_row[a]
    return total


@register_jitable
def expected_sarsa_update(q_tm1: float, r_t: float, discount_t: float, q_t_row, probs_t, alpha: float) -> float:
    """Expected SARSA: target ``r + discount sum_a' pi(a'|s') Q(s',a')`` (Sutton & Barto eq. 6.9).

    ``probs_t`` are the target policy's action probabilities in ``s'`` (the behaviour policy's
    when learning on-policy).
    """
    return move_toward(q_tm1, td_target(r_t, discount_t, expected_value(q_t_row, probs_t)), alpha)


@register_jitable
def double_q_update(q1_tm1: float, r_t: float, discount_t: float, q1_t_row, q2_t_row, alpha: float) -> float:
    """Double Q-learning update of table 1: target ``r + discount Q2(s', argmax_a Q1(s', a))``.

    Table 1 picks the action, table 2 values it, which removes the maximization bias of
    Q-learning (van Hasselt 2010; Sutton & Barto eq. 6.10). The caller flips a fair coin
    for which table plays "1".
    """
    a_star = row_argmax(q1_t_row)
    return move_toward(q1_tm1, td_target(r_t, discount_t, q2_t_row[a_star]), alpha)


@register_jitable
def n_step_return(rewards, start: int, stop: int, gamma: float, bootstrap: float) -> float:
    """``G_{t:t+n} = r_t + gamma r_{t+1} + ... + gamma^(k-1) r_{t+k-1} + gamma^k bootstrap``, k = stop - start.

    The n-step return of Sutton & Barto eq. 7.4 over ``rewards[start:stop]``; ``bootstrap`` is
    ``Q(S_{t+k}, A_{t+k})`` (0 when the episode terminated within the window).
    """
    g = bootstrap
    for i in range(stop - 1, start - 1, -1):
        g = rewards[i] + gamma * g
    return g


def discounted_returns(rewards, gamma: float, bootstrap: float = 0.0) -> list[float]:
    """Returns ``G_t = r_t + gamma G_{t+1}`` of one episode, computed backwards (S&B eq. 3.9).

    ``rewards[t]`` is the reward received on leaving the state of step ``t``. ``bootstrap`` is
    the value of the state the episode stopped in: 0 when it ended in a terminal state, the
    current estimate of that state when a time limit cut it short.
    """
    out = [0.0] * len(rewards)
    g = bootstrap
    for t in range(len(rewards) - 1, -1, -1):
        g = rewards[t] + gamma * g
        out[t] = g
    return out


def first_visit_flags(states) -> list[bool]:
    """``flags[t]`` is True when ``states[t]`` occurs for the first time at step ``t``.

    First-visit Monte Carlo updates only at those steps; every-visit at every step.
    ``states`` may hold any hashable items (state indices, ``(s, a)`` pairs, labels).
    """
    seen: set = set()
    flags = []
    for s in states:
        flags.append(s not in seen)
        seen.add(s)
    return flags


@register_jitable
def mc_update(v: float, g: float, alpha: float) -> float:
    """Monte Carlo update ``V(s) <- V(s) + alpha [G - V(s)]``; ``alpha = 1/N(s)`` is the sample average."""
    return move_toward(v, g, alpha)


# ---------------------------------------------------------------------- importance sampling (S&B 5.5-5.7)
@register_jitable
def ordinary_is_update(v: float, n: int, g: float, rho: float) -> float:
    """Ordinary importance sampling as a running mean: ``V <- V + (rho G - V) / n`` (S&B eq. 5.5).

    ``n`` counts this return, including returns whose ratio ``rho`` is 0 (they pull V toward 0).
    """
    return v + (rho * g - v) / n


@register_jitable
def weighted_is_update(v: float, c: float, g: float, w: float) -> tuple[float, float]:
    """Weighted importance sampling, incremental: ``C <- C + W``, ``V <- V + W / C (G - V)`` (S&B eq. 5.8).

    Returns ``(V, C)``; a zero weight leaves both unchanged.
    """
    if w == 0.0:
        return v, c
    c = c + w
    return v + (w / c) * (g - v), c


@register_jitable
def importance_sampling_backup(V, C, N, s: int, g: float, w: float, ordinary: bool) -> None:
    """Back ``V[s]`` up toward the return ``g`` of ratio ``w``, in place: ordinary or weighted IS.

    Counts the return in ``N[s]`` (ordinary) or its weight in ``C[s]`` (weighted), so the compiled
    kernel and the Python path of off-policy MC prediction run the same backup.
    """
    if ordinary:
        N[s] += 1
        V[s] = ordinary_is_update(V[s], N[s], g, w)
    else:
        V[s], C[s] = weighted_is_update(V[s], C[s], g, w)


# ---------------------------------------------------------------------- lambda-returns and traces (S&B ch. 12)
@register_jitable
def lambda_returns_into(rewards, next_values, T: int, gamma: float, lam: float, bootstrap: float, out) -> None:
    """Fill ``out[:T]`` with the lambda-returns of one episode (see :func:`lambda_returns`); compiled twin."""
    g = bootstrap
    for t in range(T - 1, -1, -1):
        if t == T - 1:
            out[t] = rewards[t] + gamma * bootstrap
        else:
            out[t] = rewards[t] + gamma * ((1.0 - lam) * next_values[t] + lam * g)
        g = out[t]


def lambda_returns(rewards, next_values, gamma: float, lam: float, bootstrap: float = 0.0) -> list[float]:
    """The lambda-returns ``G^lambda_t`` of one episode, backwards (Sutton & Barto eq. 12.3 in recursive form):

        G^lambda_t = r_t + gamma [(1 - lambda) V(S_{t+1}) + lambda G^lambda_{t+1}],

    with ``next_values[t] = V(S_{t+1})`` (the values before the episode's updates) and the last step's
    target ``r_{T-1} + gamma * bootstrap`` (0 after a terminal state, V of the last state after a
    truncation). ``lambda = 0`` gives the TD(0) targets, ``lambda = 1`` the Monte Carlo returns.
    """
    out = [0.0] * len(rewards)
    lambda_returns_into(rewards, next_values, len(rewards), gamma, lam, bootstrap, out)
    return out


@register_jitable
def trace_bump(e: float, replacing: bool) -> float:
    """The trace of the state just visited: ``e + 1`` (accumulating) or ``1`` (replacing) (S&B eq. 12.5)."""
    return 1.0 if replacing else e + 1.0
