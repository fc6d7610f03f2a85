"""On-policy first-visit Monte Carlo control with epsilon-soft policies (Sutton & Barto section 5.4).

Play one whole episode with the exploration strategy, then move ``Q(s, a)`` toward the
return that followed the first visit of each pair:

    Q(s, a) <- Q(s, a) + alpha_t [G_t - Q(s, a)],

with ``alpha_t = 1/N(s, a)`` (``alpha_schedule="1/n"``) giving the book's sample average.
An episode cut by a time limit bootstraps its tail from the behaviour policy's expected
value of the last state (0 after a terminal state). Compiled twin: ``mc_control_episode``
in :mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import discounted_returns, expected_value, first_visit_flags, mc_update


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of first-visit MC control; returns (undiscounted return, steps)."""
    Q = run.Q
    s, mask = run.reset()
    states, actions, rewards = [], [], []
    while True:
        a = run.act(s, mask)
        s2, r, terminated, truncated, mask2 = run.step(a)
        states.append(s)
        actions.append(a)
        rewards.append(r)
        if terminated or truncated:
            break
        s, mask = s2, mask2
    tail = 0.0 if terminated else expected_value(Q[s2], run.behaviour_probs(s2, mask2))
    first_visit_q_backup(run, states, actions, rewards, tail)
    return float(sum(rewards)), len(rewards)


def first_visit_q_backup(run: GenericRun, states: list, actions: list, rewards: list, tail: float) -> None:
    """Monte Carlo's end of episode: move each pair's first visit toward the return that followed it.

    ``tail`` is the value the return bootstraps from (0 after a terminal state); the compiled
    twin is ``first_visit_q_backup`` in :mod:`bellmanrl.tabular.kernels`.
    """
    Q = run.Q
    returns = discounted_returns(rewards, run.gamma, tail)
    pairs = list(zip(states, actions))
    for (st, at), g, first in zip(pairs, returns, first_visit_flags(pairs)):
        if first:
            Q[st][at] = mc_update(Q[st][at], g, run.rate(st, at))


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("mc-control", "control", episode, kernels.CODE_MC_CONTROL,
                  summary="on-policy first-visit Monte Carlo control, epsilon-soft", needs=("episodic",),
                  aliases=("mc",)),
)
