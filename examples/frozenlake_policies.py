"""FrozenLake: four hand-made policies, evaluated, improved until stable, and checked against value iteration.

The lecture's exercise on slippery FrozenLake 4x4 (gamma 1 by default):

1. define four deterministic policies -- "adversarial" (walks into holes whenever it can),
   "careful" (the lecture's Careful, mostly turning its back to holes), "go-get-it" (straight
   down, then right along the bottom), and a "random-looking" one (fixed digits);
2. evaluate each exactly (the linear system ``(I - gamma P_pi) v = r_pi``);
3. improve each greedily, evaluate again, and repeat until the policy is stable
   (policy iteration, one line per round);
4. show that every stable policy is optimal: its values equal value iteration's V*.

Run: ``.venv/bin/python examples/frozenlake_policies.py [--gamma 0.99] [--quick]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from bellmanrl.envs import make_mdp
from bellmanrl.mdp.policy import format_policy, parse_policy
from bellmanrl.planning import evaluate_exact, improve_policy, value_iteration

#: Tie tolerance of the improvement step: keep the current action unless another beats it by more.
IMPROVE_TOL = 1e-10

# One letter per state, row by row (L D R U; holes and goal take any letter).
POLICIES = {
    # into a hole wherever one is next door; elsewhere away from the goal
    "adversarial": "ULUL RLLL UDLL LLLL".replace(" ", ""),
    # the lecture's "Careful": mostly back to the holes; improving it once gives "Careful+"
    # (LUUU LLLL UDLL LRDL), which is optimal -- see examples/frozenlake_lecture.py
    "careful": "LUUU LLUL UDLL LRRL".replace(" ", ""),
    # straight down the left edge, then right along the bottom row
    "go-get-it": "DRRD DDDD DDDD RRRD".replace(" ", ""),
    # fixed digits that look random
    "random-looking": "RDLU URDL DULR LRUD".replace(" ", ""),
}


def load_model(gamma: float):
    return make_mdp("bellmanrl/FrozenLake-v0", map_name="4x4", is_slippery=True).with_gamma(gamma)


def solve(mdp):
    """V* by value iteration, with how it was obtained."""
    res = value_iteration(mdp, epsilon=1e-10)
    return res.V, f"bellmanrl.planning, {res.iterations} sweeps"


def arrows(mdp, pi) -> str:
    text = format_policy(pi, mdp.action_labels)
    return " ".join("".join("." if mdp.terminal[r * 4 + c] else text[r * 4 + c] for c in range(4)) for r in range(4))


def improve_until_stable(mdp, pi, max_rounds: int = 50):
    """Policy iteration from ``pi``: returns the rounds as (policy, v_pi, n_changed)."""
    rounds = []
    for _ in range(max_rounds):
        v = evaluate_exact(mdp, pi)  # (I - gamma P_pi) v = r_pi
        step = improve_policy(mdp, v, pi, atol=IMPROVE_TOL)
        rounds.append((pi, v, step.n_changed))
        if not step.changed:
            break
        pi = step.policy
    return rounds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gamma", type=float, default=1.0, help="discount (default 1, as in the lecture)")
    ap.add_argument("--quick", action="store_true", help="accepted for symmetry with the other examples (already fast)")
    args = ap.parse_args(argv)
    mdp = load_model(args.gamma)
    V_star, how = solve(mdp)
    start = int(np.argmax(mdp.initial))
    print(f"value iteration ({how}): V*(start) = {V_star[start]:.6f}")
    print()
    worst = 0.0
    for name, text in POLICIES.items():
        pi0 = parse_policy(text, mdp)
        rounds = improve_until_stable(mdp, pi0)
        print(f"{name}: {arrows(mdp, pi0)}")
        for k, (pi, v, changed) in enumerate(rounds):
            note = "stable" if changed == 0 else f"{changed} state(s) change"
            print(f"  round {k}: V(start) = {v[start] + 0.0:.6f}   policy {arrows(mdp, pi)}   {note}")
        v_final = rounds[-1][1]
        gap = float(np.max(np.abs(v_final - V_star)))
        worst = max(worst, gap)
        print(f"  stable after {len(rounds) - 1} improvement(s); max |v_pi - V*| = {gap:.2e} -> "
              f"{'optimal' if gap < 1e-6 else 'NOT optimal'}")
        print()
    print(f"every stable policy matches value iteration within {worst:.1e}" if worst < 1e-6 else "mismatch!")
    return 0 if worst < 1e-6 else 1


if __name__ == "__main__":
    raise SystemExit(main())
