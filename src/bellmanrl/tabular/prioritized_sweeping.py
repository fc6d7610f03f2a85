"""Prioritized sweeping for a deterministic environment (Moore & Atkeson 1993; Sutton & Barto section 8.4).

Instead of planning on uniformly drawn pairs, keep a priority queue of pairs whose value would
change a lot. After each real step ``(s, a, r, s')`` the model records the outcome and the pair
enters the queue with priority ``P = |r + discount max_a' Q(s', a') - Q(s, a)|`` when ``P > theta``.
Then up to ``planning_steps`` times: pop the highest-priority pair, update it from the model, and
queue every predecessor ``(s_bar, a_bar)`` known to lead to ``s`` whose own priority now exceeds
``theta``. A pair already queued keeps the higher of its priorities. All learning happens in the
planning loop (the book's box): with ``planning_steps = 0`` nothing is learned. Compiled twin (the
queue a binary heap in two arrays, predecessors in linked lists): ``prioritized_sweeping_episode`` in
:mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

import heapq

from bellmanrl.tabular import kernels
from bellmanrl.tabular.generic import GenericRun
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import move_toward, row_max


def priority(q_sa: float, r: float, discount: float, q_next_row) -> float:
    """``|r + discount max_a' Q(s', a') - Q(s, a)|``, the size of the update the pair is owed."""
    return abs(r + discount * row_max(q_next_row) - q_sa)


def _push(queue: list, best: dict, pair, p: float, counter: list) -> None:
    if p > best.get(pair, -1.0):
        best[pair] = p
        counter[0] += 1
        heapq.heappush(queue, (-p, counter[0], pair))


def _pop(queue: list, best: dict):
    while queue:
        negp, _, pair = heapq.heappop(queue)
        if best.get(pair) == -negp:  # not a stale entry of a pair since re-queued higher
            del best[pair]
            return pair
    return None


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of prioritized sweeping; returns (undiscounted return, steps)."""
    Q, gamma = run.Q, run.gamma
    n, theta = run.config.planning_steps, run.config.theta
    mem = run.memory
    model: dict = mem.setdefault("model", {})
    predecessors: dict = mem.setdefault("predecessors", {})
    queue: list = mem.setdefault("queue", [])
    best: dict = mem.setdefault("best", {})
    counter: list = mem.setdefault("counter", [0])
    s, mask = run.reset()
    while True:
        a = run.act(s, mask)
        s2, r, terminated, truncated, mask2 = run.step(a)
        model[(s, a)] = (r, s2, terminated)
        predecessors.setdefault(s2, set()).add((s, a))
        p = priority(Q[s][a], r, 0.0 if terminated else gamma, Q[s2])
        if p > theta:
            _push(queue, best, (s, a), p, counter)
        for _ in range(n):
            pair = _pop(queue, best)
            if pair is None:
                break
            ps, pa = pair
            pr, ps2, pterm = model[pair]
            target = pr + (0.0 if pterm else gamma) * row_max(Q[ps2])
            Q[ps][pa] = move_toward(Q[ps][pa], target, run.rate(ps, pa))
            for bs, ba in predecessors.get(ps, ()):
                br, _, bterm = model[(bs, ba)]
                bp = priority(Q[bs][ba], br, 0.0 if bterm else gamma, Q[ps])
                if bp > theta:
                    _push(queue, best, (bs, ba), bp, counter)
        if terminated or truncated:
            return run.outcome()
        s, mask = s2, mask2


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("prioritized-sweeping", "control", episode, kernels.CODE_PRIORITIZED_SWEEPING,
                  needs=("deterministic",),
                  summary="planning by a priority queue of large updates (config.planning_steps, theta)"),
)
