"""The notes' five rooms: Q-learning by hand (alpha = 1), then to convergence, matched by value iteration.

Rooms 0-4 and the outside 5; doors 0-4, 1-3, 1-5, 2-3, 3-4, 4-5; reward 100 for entering 5
(the goal, terminal), 0 otherwise; gamma 0.8. The deterministic update of the notes is
Q-learning with alpha = 1,

    q(s, a) <- r + gamma max_a' q(s', a')      (0 after the goal).

1. the notes' two hand-worked episodes: from room 1 through door 5 (q(1, 5) = 100), then from
   room 3 through door 1 (q(3, 1) = 0.8 * 100 = 80) and on to 5;
2. random episodes (doors drawn uniformly, one seeded generator) until a whole pass changes
   nothing: the table the notes build, 100 into the goal, 80 one door further, 64 two doors;
3. value iteration on the same exact model (``bellmanrl/FiveRooms-v0``) gives the same table.

Run: ``python examples/five_rooms.py [--seed 0] [--episodes 200]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from bellmanrl.envs import make_mdp
from bellmanrl.envs.rooms import GOAL, door_mask
from bellmanrl.planning import value_iteration
from bellmanrl.tabular.updates import q_learning_update

ALPHA = 1.0  # the notes' update replaces q(s, a) by its target


def step(mdp, s: int, a: int) -> tuple[int, float]:
    """The deterministic move of the model: (next room, reward)."""
    s2 = int(np.argmax(mdp.P_dense()[s, a]))
    return s2, float(mdp.R_dense()[s, a, s2])


def update(q: np.ndarray, mdp, s: int, a: int) -> int:
    """One Q-learning update with alpha = 1; returns the next room."""
    s2, r = step(mdp, s, a)
    discount = 0.0 if mdp.terminal[s2] else mdp.gamma
    q[s, a] = q_learning_update(q[s, a], r, discount, q[s2], ALPHA)
    return s2


def table(q: np.ndarray, mask: np.ndarray) -> str:
    """The q table, rooms down, doors across; '.' where no door exists."""
    head = "room " + "".join(f"{j:>7}" for j in range(q.shape[1]))
    rows = ["  " + f"{s:<3}" + "".join(f"{q[s, j]:>7.1f}" if mask[s, j] else f"{'.':>7}" for j in range(q.shape[1]))
            for s in range(q.shape[0]) if s != GOAL]
    return "\n".join([head, *rows])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="seed of the random episodes (default 0)")
    ap.add_argument("--episodes", type=int, default=200, help="most random episodes to run (default 200)")
    args = ap.parse_args(argv)
    mdp = make_mdp("bellmanrl/FiveRooms-v0")
    mask = door_mask()
    q = np.zeros((mdp.n_states, mdp.n_actions))

    print("episode 1, by hand: room 1 -> door 5")
    update(q, mdp, 1, 5)
    print(f"  q(1, 5) = 100 + 0.8 * max q(5, .) = {q[1, 5]:g}")
    print("episode 2, by hand: room 3 -> door 1 -> door 5")
    s = update(q, mdp, 3, 1)
    print(f"  q(3, 1) = 0 + 0.8 * max q(1, .) = {q[3, 1]:g}")
    update(q, mdp, s, 5)
    print(f"  q(1, 5) = {q[1, 5]:g} (unchanged)")

    rng = np.random.default_rng(args.seed)
    quiet, ran = 0, 0
    for ran in range(1, args.episodes + 1):
        before = q.copy()
        s = int(rng.integers(0, GOAL))
        for _ in range(100):
            a = int(rng.choice(np.flatnonzero(mask[s])))
            s = update(q, mdp, s, a)
            if mdp.terminal[s]:
                break
        quiet = quiet + 1 if np.array_equal(q, before) else 0
        if quiet >= 50 and np.all(q[mask[:GOAL].nonzero()] > 0):
            break
    print(f"\nafter {ran} random episodes (seed {args.seed}; the last {quiet} changed nothing):")
    print(table(q, mask))

    vi = value_iteration(mdp, epsilon=1e-10)
    gap = float(np.max(np.abs(q - vi.Q)[mask]))
    print("\nvalue iteration on the same model, Q(s, a) = r + 0.8 V*(s'):")
    print(table(vi.Q, mask))
    print(f"\nmax |q - Q*| over the doors = {gap:.2e} -> {'match' if gap < 1e-6 else 'MISMATCH'}")
    return 0 if gap < 1e-6 else 1


if __name__ == "__main__":
    raise SystemExit(main())
