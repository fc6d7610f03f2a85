"""Shortest paths as dynamic programming: value iteration at gamma = 1 is Bellman-Ford.

A weighted directed graph is a deterministic model (``examples/models/shortest_path.toml``):
nodes are states, the target is terminal, each action follows one edge and pays minus its
cost. Bellman-Ford's synchronous relaxation to the target,

    d_k(v) = min(d_{k-1}(v), min over edges v -> u of [c(v, u) + d_{k-1}(u)]),   d_0 = 0 at T, inf elsewhere,

is value iteration's sweep ``V_k(v) = max_a [r(v, a) + V_{k-1}(u)]`` with ``V = -d``: start
value iteration from ``V_0 = 0`` at T and ``-M`` elsewhere (``M`` larger than any path cost,
standing for "no path yet") and every sweep equals a relaxation round; ``d_k`` is the
shortest distance over paths of at most ``k`` edges. With ``n`` nodes, ``n - 1`` rounds
suffice; if round ``n`` still changes a distance, a negative cycle is reachable and no
shortest path exists: both algorithms see it, and this script reports it.

Run: ``python examples/shortest_path.py [examples/models/shortest_path_negative_cycle.toml]``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from bellmanrl.mdp.io import load_model
from bellmanrl.planning import value_iteration


def edges(mdp) -> list[tuple[int, int, float]]:
    """The graph's edges ``(v, u, cost)`` read back from the deterministic model (duplicates merged)."""
    out = set()
    for s, _, s2, p, r in mdp.transitions():
        if not mdp.terminal[s] and p > 0:
            out.add((s, s2, -r))
    return sorted(out)


def bellman_ford_rounds(n: int, graph: list[tuple[int, int, float]], target: int, rounds: int) -> list[np.ndarray]:
    """Textbook synchronous Bellman-Ford to ``target``: the distances after each of ``rounds`` rounds."""
    d = np.full(n, math.inf)
    d[target] = 0.0
    out = [d.copy()]
    for _ in range(rounds):
        new = d.copy()
        for v, u, c in graph:
            new[v] = min(new[v], c + d[u])
        d = new
        out.append(d.copy())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default="examples/models/shortest_path.toml", help="graph model file")
    args = ap.parse_args(argv)
    mdp = load_model(args.model).with_gamma(1.0)
    n, labels = mdp.n_states, mdp.state_labels
    (target,) = np.flatnonzero(mdp.terminal)
    graph = edges(mdp)
    big = 1.0 + n * sum(abs(c) for *_, c in graph)  # "no path yet": below any walk's value
    V0 = np.where(mdp.terminal, 0.0, -big)
    vi = value_iteration(mdp, V0=V0, max_iter=n, return_history=True, epsilon=1e-12)
    bf = bellman_ford_rounds(n, graph, int(target), n)

    def show(x: float) -> str:
        return "inf" if x > big / 2 else f"{x:g}"

    print(f"{mdp.name}: {n} nodes, {len(graph)} edges, target {labels[target]}")
    print("round k   " + "  ".join(f"{lab:>5}" for lab in labels)
          + "   (distance -V_k from value iteration; = Bellman-Ford d_k)")
    agree = True
    for k, V in enumerate(vi.history):
        dist = -V + 0.0  # no "-0" for the target
        reached = np.isfinite(bf[k])
        same = bool(np.all((dist < big / 2) == reached) and np.allclose(dist[reached], bf[k][reached]))
        agree &= same
        row = "  ".join(f"{show(x):>5}" for x in dist)
        print(f"  {k:<7} {row}" + ("" if same else "   <- differs from Bellman-Ford!"))
    changed = [labels[v] for v in range(n) if bf[n][v] < bf[n - 1][v]]
    if changed:
        print(f"negative cycle: round {n} (= number of nodes) still lowers the distance of {', '.join(changed)}, "
              "so no shortest path exists")
    else:
        start = int(np.argmax(mdp.initial))
        path, s = [labels[start]], start
        while not mdp.terminal[s]:
            s = int(np.argmax(mdp.P_dense()[s, vi.policy[s]]))
            path.append(labels[s])
        print(f"no change in round {n - 1} or after: shortest distances found; from {labels[start]}: "
              f"{' -> '.join(path)}, cost {-vi.history[-1][start]:g}")
    print("every value-iteration sweep equals a Bellman-Ford round" if agree else "MISMATCH")
    return 0 if agree else 1


if __name__ == "__main__":
    raise SystemExit(main())
