"""Q-learning: off-policy TD control (Watkins 1989; Sutton & Barto section 6.5).

Behave by the exploration strategy, learn the greedy policy's values:

    Q(s, a) <- Q(s, a) + alpha [r + discount max_a' Q(s', a') - Q(s, a)]

with ``discount = 0`` after a terminal step and ``gamma`` otherwise (a time-limit truncation
still bootstraps). :func:`episode` is the generic path (any Gymnasium environment); the
compiled twin is ``q_learning_episode`` in :mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import q_learning_update


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of Q-learning; returns (undiscounted return, steps)."""
    Q, gamma = run.Q, run.gamma
    s, mask = run.reset()
    while True:
        a = run.act(s, mask)
        s2, r, terminated, truncated, mask2 = run.step(a)
        discount = 0.0 if terminated else gamma
        Q[s][a] = q_learning_update(Q[s][a], r, discount, run.target_row(s2, mask2), run.rate(s, a))
        if terminated or truncated:
            return run.outcome()
        s, mask = s2, mask2


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("q-learning", "control", episode, kernels.CODE_Q_LEARNING, summary="off-policy TD control",
                  aliases=("qlearning", "q")),
)
