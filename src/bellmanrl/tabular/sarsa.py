"""SARSA: on-policy TD control (Rummery & Niranjan 1994; Sutton & Barto section 6.4).

Learn the values of the policy being followed, from the quintuple (s, a, r, s', a'):

    Q(s, a) <- Q(s, a) + alpha [r + discount Q(s', a') - Q(s, a)]

``a'`` is chosen by the exploration strategy before the update, as in the book's box. After
a terminal step the target is ``r``; after a time-limit truncation ``a'`` is still drawn
(not taken) so the target bootstraps. Compiled twin: ``sarsa_episode`` in
:mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import sarsa_update


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of SARSA; returns (undiscounted return, steps)."""
    Q, gamma = run.Q, run.gamma
    s, mask = run.reset()
    a = run.act(s, mask)
    while True:
        s2, r, terminated, truncated, mask2 = run.step(a)
        a2, q_next = run.next_action(s2, mask2, terminated)
        discount = 0.0 if terminated else gamma
        Q[s][a] = sarsa_update(Q[s][a], r, discount, q_next, run.rate(s, a))
        if terminated or truncated:
            return run.outcome()
        s, a, mask = s2, a2, mask2


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("sarsa", "control", episode, kernels.CODE_SARSA, summary="on-policy TD control"),
)
