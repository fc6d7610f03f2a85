"""Dyna-Q and Dyna-Q+: Q-learning plus planning with a learned model (Sutton & Barto sections 8.2-8.3).

Every real step does a Q-learning update, records the transition in a deterministic model
(``Model(s, a) = (r, s', terminated)``, the last outcome seen), then does ``planning_steps``
simulated updates on pairs drawn uniformly from those already tried:

    Q(s, a) <- Q(s, a) + alpha [r + discount max_a' Q(s', a') - Q(s, a)].

Dyna-Q+ adds an exploration bonus ``kappa sqrt(tau)`` to the simulated reward of a pair last tried
``tau`` real steps ago, and (as in the book's footnote) lets planning consider actions never tried
from a visited state, modelled as returning to that state with reward 0. ``planning_steps = 0`` is
one-step tabular Q-learning. The model assumes deterministic dynamics (the book's tabular Dyna-Q);
in a stochastic environment it plans with the last outcome of each pair. Planning updates count as
visits for a count-based learning rate. Compiled twin (the learned model in flat arrays):
``dyna_episode`` in :mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

import math

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import q_learning_update


def q_planning_update(Q, model: dict, s: int, a: int, gamma: float, alpha: float, bonus: float = 0.0) -> None:
    """One simulated Q-learning update of ``(s, a)`` from the model (plus Dyna-Q+'s bonus reward)."""
    r, s2, terminated = model[(s, a)]
    Q[s][a] = q_learning_update(Q[s][a], r + bonus, 0.0 if terminated else gamma, Q[s2], alpha)


def dyna_q_plus_bonus(kappa: float, tau: int) -> float:
    """Dyna-Q+'s exploration bonus ``kappa sqrt(tau)`` for a pair last tried ``tau`` real steps ago."""
    return kappa * math.sqrt(tau)


def _episode(run: GenericRun, plus: bool) -> tuple[float, int]:
    Q, gamma = run.Q, run.gamma
    n = run.config.planning_steps
    kappa = run.config.kappa
    mem = run.memory
    model: dict = mem.setdefault("model", {})
    pairs: list = mem.setdefault("pairs", [])  # observed (s, a), in first-seen order, for uniform draws
    last_tried: dict = mem.setdefault("last_tried", {})
    seen_states: set = mem.setdefault("states", set())
    A = run.n_actions
    s, mask = run.reset()
    while True:
        if plus and s not in seen_states:  # untried actions of a new state: "back to s with reward 0"
            seen_states.add(s)
            for b in range(A):
                if (s, b) not in model:
                    model[(s, b)] = (0.0, s, False)
                    pairs.append((s, b))
                    last_tried[(s, b)] = 0
        a = run.act(s, mask)
        s2, r, terminated, truncated, mask2 = run.step(a)
        Q[s][a] = q_learning_update(Q[s][a], r, 0.0 if terminated else gamma, run.target_row(s2, mask2),
                                    run.rate(s, a))
        if (s, a) not in model:
            pairs.append((s, a))
        model[(s, a)] = (r, s2, terminated)
        last_tried[(s, a)] = run.global_step
        for _ in range(n):
            ps, pa = pairs[min(int(run.uniform() * len(pairs)), len(pairs) - 1)]
            bonus = dyna_q_plus_bonus(kappa, run.global_step - last_tried[(ps, pa)]) if plus else 0.0
            q_planning_update(Q, model, ps, pa, gamma, run.rate(ps, pa), bonus)
        if terminated or truncated:
            return run.outcome()
        s, mask = s2, mask2


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of Dyna-Q; returns (undiscounted return, steps)."""
    return _episode(run, False)


def plus_episode(run: GenericRun) -> tuple[float, int]:
    """One episode of Dyna-Q+; returns (undiscounted return, steps)."""
    return _episode(run, True)


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("dyna-q", "control", episode, kernels.CODE_DYNA_Q, needs=("deterministic",),
                  summary="Q-learning plus planning_steps updates from a learned model per step", aliases=("dynaq",)),
    AlgorithmSpec("dyna-q-plus", "control", plus_episode, kernels.CODE_DYNA_Q_PLUS, needs=("deterministic",),
                  summary="Dyna-Q with the exploration bonus kappa sqrt(tau) (changing environments)",
                  aliases=("dyna-q+",)),
)
