"""n-step TD and TD(lambda) prediction of v_pi (Sutton & Barto sections 7.1, 12.1 and 12.2).

- ``n-step-td``: ``V(S_tau) <- V(S_tau) + alpha [G_{tau:tau+n} - V(S_tau)]`` with the n-step return
  ``G = r_tau + ... + gamma^(n-1) r_tau+n-1 + gamma^n V(S_tau+n)`` (eq. 7.2); ``n = 1`` is TD(0),
  ``n >= episode length`` is constant-alpha Monte Carlo. ``n`` is ``TabularConfig.n_step``.
- ``td-lambda``: the *offline* lambda-return algorithm: after the episode, move every visited state
  toward its lambda-return ``G^lambda_t`` computed with the values the episode began with.
- ``td-lambda-online``: TD(lambda) with eligibility traces, updating every step:
  ``delta = r + discount V(s') - V(s)``; ``E(s) <- E(s) + 1`` (accumulating) or ``1`` (replacing);
  ``V <- V + alpha delta E``; ``E <- gamma lambda E`` (``config.lambda_``, ``config.trace``).

A terminated episode does not bootstrap, a truncated one bootstraps from V of the state it stopped
in. Compiled twins: ``n_step_td_episode``, ``td_lambda_offline_episode`` and
``td_lambda_online_episode`` in :mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun, play_episode
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import lambda_returns, move_toward, n_step_return, trace_bump


def _play(run: GenericRun) -> tuple[list[int], list[float], bool]:
    """Follow the evaluated policy for one episode: states ``S_0..S_T``, rewards, terminated."""
    states, _, rewards, terminated, last = play_episode(run, lambda s, _: run.policy_action(s))
    return states + [last], rewards, terminated


def n_step_episode(run: GenericRun) -> tuple[float, int]:
    """One episode of n-step TD, updating as the book's algorithm does (tau = t - n + 1)."""
    V, gamma, n = run.V, run.gamma, run.config.n_step
    s, _ = run.reset()
    states, rewards = [s], []
    T = None
    terminated = False
    t = 0
    while True:
        if T is None:
            s2, r, terminated, truncated, _ = run.step(run.policy_action(states[t]))
            rewards.append(r)
            states.append(s2)
            if terminated or truncated:
                T = t + 1
        tau = t - n + 1
        if tau >= 0:
            stop = min(tau + n, T) if T is not None else tau + n
            boot = V[states[stop]] if (T is None or tau + n < T or not terminated) else 0.0
            st = states[tau]
            V[st] = move_toward(V[st], n_step_return(rewards, tau, stop, gamma, boot), run.rate_v(st))
        if T is not None and tau == T - 1:
            return float(sum(rewards)), len(rewards)
        t += 1


def lambda_return_episode(run: GenericRun) -> tuple[float, int]:
    """One episode of the offline lambda-return algorithm."""
    V = run.V
    states, rewards, terminated = _play(run)
    boot = 0.0 if terminated else V[states[-1]]
    targets = lambda_returns(rewards, [V[x] for x in states[1:]], run.gamma, run.config.lambda_, boot)
    for st, g in zip(states[:-1], targets):
        V[st] = move_toward(V[st], g, run.rate_v(st))
    return float(sum(rewards)), len(rewards)


def td_lambda_online_episode(run: GenericRun) -> tuple[float, int]:
    """One episode of online TD(lambda) with eligibility traces."""
    V, gamma = run.V, run.gamma
    decay = gamma * run.config.lambda_
    replacing = run.config.trace == "replacing"
    E: dict[int, float] = {}
    s, _ = run.reset()
    total, steps = 0.0, 0
    while True:
        s2, r, terminated, truncated, _ = run.step(run.policy_action(s))
        total += r
        steps += 1
        delta = r + (0.0 if terminated else gamma) * V[s2] - V[s]
        alpha = run.rate_v(s)
        E[s] = trace_bump(E.get(s, 0.0), replacing)
        for x in list(E):
            V[x] += alpha * delta * E[x]
            E[x] *= decay
            if E[x] < 1e-12:
                del E[x]
        if terminated or truncated:
            return total, steps
        s = s2


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("n-step-td", "prediction", n_step_episode, kernels.CODE_N_STEP_TD,
                  summary="n-step TD prediction (config.n_step; n = 1 is TD(0))", aliases=("nstep-td",)),
    AlgorithmSpec("td-lambda", "prediction", lambda_return_episode, kernels.CODE_TD_LAMBDA,
                  summary="offline lambda-return algorithm (config.lambda_)", needs=("episodic",),
                  aliases=("td(lambda)", "td-λ")),
    AlgorithmSpec("td-lambda-online", "prediction", td_lambda_online_episode, kernels.CODE_TD_LAMBDA_ONLINE,
                  summary="TD(lambda) with eligibility traces (config.lambda_, config.trace)"),
)
