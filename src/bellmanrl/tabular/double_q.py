"""Double Q-learning (van Hasselt 2010; Sutton & Barto section 6.7).

Two tables; behave on their sum, and at each step a fair coin picks the table to update:
the updated table chooses the next action, the other one values it,

    Q1(s, a) <- Q1(s, a) + alpha [r + discount Q2(s', argmax_a' Q1(s', a')) - Q1(s, a)],

which removes Q-learning's maximization bias. The reported Q is ``(Q1 + Q2) / 2``.
Compiled twin: ``double_q_episode`` in :mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import double_q_update


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of Double Q-learning; returns (undiscounted return, steps)."""
    Q1, Q2, gamma = run.Q, run.Q2, run.gamma
    s, mask = run.reset()
    while True:
        a = run.act(s, mask)
        s2, r, terminated, truncated, mask2 = run.step(a)
        discount = 0.0 if terminated else gamma
        alpha = run.rate(s, a)
        if run.uniform() < 0.5:
            first, second = Q1, Q2
        else:
            first, second = Q2, Q1
        first[s][a] = double_q_update(
            first[s][a], r, discount, run.target_row(s2, mask2, first), run.target_row(s2, mask2, second), alpha
        )
        if terminated or truncated:
            return run.outcome()
        s, mask = s2, mask2


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("double-q", "control", episode, kernels.CODE_DOUBLE_Q, tables=2,
                  summary="Double Q-learning (two tables, no maximization bias)",
                  aliases=("doubleq", "double-q-learning")),
)
