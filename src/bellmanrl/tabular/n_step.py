"""n-step SARSA (Sutton & Barto section 7.2).

Between the one-step target of SARSA and the full return of Monte Carlo: update
``Q(S_tau, A_tau)`` toward the n-step return

    G = r_tau + gamma r_tau+1 + ... + gamma^(n-1) r_tau+n-1 + gamma^n Q(S_tau+n, A_tau+n),

dropping the bootstrap term when the episode terminated inside the window and keeping it
(from the state and drawn action where a time limit cut the episode) after a truncation.
``n`` is ``TabularConfig.n_step``; ``n = 1`` is SARSA. Compiled twin: ``n_step_sarsa_episode``
in :mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import move_toward, n_step_return


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of n-step SARSA; returns (undiscounted return, steps)."""
    Q, gamma, n = run.Q, run.gamma, run.config.n_step
    s, mask = run.reset()
    states, actions, rewards = [s], [run.act(s, mask)], []
    T = None  # steps in the episode, known once it ends
    terminated = False
    t = 0
    while True:
        if T is None:
            s2, r, terminated, truncated, mask2 = run.step(actions[t])
            rewards.append(r)
            if terminated:
                T = t + 1
            else:
                states.append(s2)
                actions.append(run.act(s2, mask2))
                if truncated:
                    T = t + 1
        tau = t - n + 1
        if tau >= 0:
            stop = min(tau + n, T) if T is not None else tau + n
            boot = 0.0
            if T is None or tau + n < T or not terminated:
                boot = Q[states[stop]][actions[stop]]
            g = n_step_return(rewards, tau, stop, gamma, boot)
            st, at = states[tau], actions[tau]
            Q[st][at] = move_toward(Q[st][at], g, run.rate(st, at))
        if T is not None and tau == T - 1:
            return float(sum(rewards)), len(rewards)
        t += 1


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("n-step-sarsa", "control", episode, kernels.CODE_N_STEP_SARSA,
                  summary="n-step SARSA (config.n_step; n = 1 is SARSA)", aliases=("nstep-sarsa", "n-step")),
)
