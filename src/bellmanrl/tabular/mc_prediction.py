"""Monte Carlo prediction of v_pi, first-visit and every-visit (Sutton & Barto section 5.1).

Follow the evaluated policy for a whole episode, then move ``V(s)`` toward the observed
return ``G_t`` at the first visit of each state (first-visit) or at every visit:

    V(s) <- V(s) + alpha_t [G_t - V(s)].

``alpha_schedule="1/n"`` gives the sample average (the book's "average of returns"); a
constant ``alpha`` the constant-alpha MC of eq. 6.1. A time-limit truncation bootstraps
the tail from ``V`` of the last state. Compiled twin: ``mc_prediction_episode`` in
:mod:`bellmanrl.tabular.kernels`; recorded episodes: :mod:`bellmanrl.tabular.offline`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import discounted_returns, first_visit_flags, mc_update


def episode(run: GenericRun, first_visit: bool = True) -> tuple[float, int]:
    """One episode of MC prediction; returns (undiscounted return, steps)."""
    V = run.V
    s, _ = run.reset()
    states, rewards = [], []
    while True:
        a = run.policy_action(s)
        s2, r, terminated, truncated, _ = run.step(a)
        states.append(s)
        rewards.append(r)
        if terminated or truncated:
            break
        s = s2
    returns = discounted_returns(rewards, run.gamma, 0.0 if terminated else V[s2])
    flags = first_visit_flags(states) if first_visit else [True] * len(states)
    for st, g, use in zip(states, returns, flags):
        if use:
            V[st] = mc_update(V[st], g, run.rate_v(st))
    return float(sum(rewards)), len(rewards)


def first_visit_episode(run: GenericRun) -> tuple[float, int]:
    """First-visit MC prediction episode."""
    return episode(run, True)


def every_visit_episode(run: GenericRun) -> tuple[float, int]:
    """Every-visit MC prediction episode."""
    return episode(run, False)


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("mc-first-visit", "prediction", first_visit_episode, kernels.CODE_MC_FIRST_VISIT,
                  summary="first-visit Monte Carlo prediction of v_pi", needs=("episodic",)),
    AlgorithmSpec("mc-every-visit", "prediction", every_visit_episode, kernels.CODE_MC_EVERY_VISIT,
                  summary="every-visit Monte Carlo prediction of v_pi", needs=("episodic",)),
)
