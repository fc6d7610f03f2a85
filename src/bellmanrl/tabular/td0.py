"""TD(0) prediction of v_pi (Sutton 1988; Sutton & Barto section 6.1).

After every step of the evaluated policy,

    V(s) <- V(s) + alpha [r + discount V(s') - V(s)],

``discount = 0`` when ``s'`` is terminal and ``gamma`` otherwise, truncation included.
Compiled twin: ``td0_episode`` in :mod:`bellmanrl.tabular.kernels`; recorded episodes:
:mod:`bellmanrl.tabular.offline`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import td0_update


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of TD(0) prediction; returns (undiscounted return, steps)."""
    V, gamma = run.V, run.gamma
    s, _ = run.reset()
    while True:
        a = run.policy_action(s)
        s2, r, terminated, truncated, _ = run.step(a)
        discount = 0.0 if terminated else gamma
        V[s] = td0_update(V[s], r, discount, V[s2], run.rate_v(s))
        if terminated or truncated:
            return run.outcome()
        s = s2


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("td0", "prediction", episode, kernels.CODE_TD0, summary="TD(0) prediction of v_pi",
                  aliases=("td", "td-0")),
)
