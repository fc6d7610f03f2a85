"""SARSA(lambda) with eligibility traces (Rummery & Niranjan 1994; Sutton & Barto section 12.7).

Every step computes SARSA's TD error and spreads it backwards over recently visited pairs:

    delta = r + discount Q(s', a') - Q(s, a)
    E(s, a) <- E(s, a) + 1   (accumulating)   or   1   (replacing)
    Q <- Q + alpha delta E ;  E <- gamma lambda E       (over the active pairs)

``lambda = 0`` is SARSA; ``lambda -> 1`` approaches Monte Carlo. ``alpha`` is the learning
rate of the pair just visited (constant by default). Traces are cleared at the start of
each episode; a truncated episode bootstraps from the drawn next action, a terminated one
does not. Compiled twin: ``sarsa_lambda_episode`` in :mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of SARSA(lambda); returns (undiscounted return, steps)."""
    Q, gamma = run.Q, run.gamma
    lam, replacing = run.config.lambda_, run.config.trace == "replacing"
    traces: dict[tuple[int, int], float] = {}
    s, mask = run.reset()
    a = run.act(s, mask)
    while True:
        s2, r, terminated, truncated, mask2 = run.step(a)
        a2, q_next = run.next_action(s2, mask2, terminated)
        discount = 0.0 if terminated else gamma
        delta = r + discount * q_next - Q[s][a]
        alpha = run.rate(s, a)
        traces[(s, a)] = 1.0 if replacing else traces.get((s, a), 0.0) + 1.0
        decay = gamma * lam
        for (si, ai), e in list(traces.items()):
            Q[si][ai] += alpha * delta * e
            e *= decay
            if e < 1e-12:
                del traces[(si, ai)]
            else:
                traces[(si, ai)] = e
        if terminated or truncated:
            return run.outcome()
        s, a, mask = s2, a2, mask2


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("sarsa-lambda", "control", episode, kernels.CODE_SARSA_LAMBDA,
                  summary="SARSA(lambda) with eligibility traces (config.lambda_, config.trace)",
                  aliases=("sarsa(lambda)", "sarsa-λ")),
)
