"""Expected SARSA (van Seijen et al. 2009; Sutton & Barto section 6.6).

Replace SARSA's sampled ``Q(s', a')`` by its expectation under the behaviour policy:

    Q(s, a) <- Q(s, a) + alpha [r + discount sum_a' pi(a'|s') Q(s', a') - Q(s, a)]

``pi`` is the exploration strategy's distribution in ``s'`` (epsilon-greedy with the greedy
mass split over exact ties, or the Boltzmann softmax; UCB, being deterministic, uses the
greedy distribution). Compiled twin: ``expected_sarsa_episode`` in
:mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import expected_sarsa_update


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of Expected SARSA; returns (undiscounted return, steps)."""
    Q, gamma = run.Q, run.gamma
    s, mask = run.reset()
    while True:
        a = run.act(s, mask)
        s2, r, terminated, truncated, mask2 = run.step(a)
        discount = 0.0 if terminated else gamma
        probs = run.behaviour_probs(s2, mask2) if not terminated else [0.0] * run.n_actions
        Q[s][a] = expected_sarsa_update(Q[s][a], r, discount, Q[s2], probs, run.rate(s, a))
        if terminated or truncated:
            return run.outcome()
        s, mask = s2, mask2


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("expected-sarsa", "control", episode, kernels.CODE_EXPECTED_SARSA,
                  summary="TD control with the expected next value", aliases=("expectedsarsa",)),
)
