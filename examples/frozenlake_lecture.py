"""FrozenLake as the lecture computes it: its evaluation tables, and Careful -> Careful+.

Slippery FrozenLake 4x4 (Gymnasium's map and dynamics), policies written one letter per
state, row by row (L D R U; holes and the goal take any letter):

1. the lecture's "random generated" policy ``RLDU L.R. UDU. .RD.`` evaluated at gamma = 1
   by synchronous sweeps from ``v_0 = 0``: the tables ``v_1, v_2, v_3`` (v_1(14) = 1/3,
   v_2(13) = 1/9, v_2(14) = 4/9, then v_3 non-zero only at 9, 13, 14 in the last two rows);
2. the lecture's "Careful" policy ``LUUULLULUDLLLRRL`` at gamma = 0.99: its values, its Q
   table, the greedy improvement ("Careful+"), and Careful+'s values and Q table -- Careful+
   is optimal (value iteration agrees).

Run: ``python examples/frozenlake_lecture.py``.
"""

from __future__ import annotations

import numpy as np

from bellmanrl.envs import make_mdp
from bellmanrl.mdp.policy import format_policy, parse_policy
from bellmanrl.planning import evaluate_exact, evaluate_policy, improve_policy, value_iteration

#: The lecture's policies, under its names, with the discount it evaluates each at.
RANDOM_GENERATED = "RLDU L.R. UDU. .RD."
CAREFUL = "LUUULLULUDLLLRRL"
EVALUATION_GAMMA = 1.0
CAREFUL_GAMMA = 0.99
#: Improvement keeps the current action unless another is better by more than this.
IMPROVE_TOL = 1e-10


def grid(v: np.ndarray, fmt: str = "{:6.3f}") -> str:
    """A 16-vector as the 4x4 map, row by row."""
    return "\n".join("  " + " ".join(fmt.format(x + 0.0) for x in v[r * 4:(r + 1) * 4]) for r in range(4))


def q_table(mdp, Q: np.ndarray) -> str:
    """Q(s, a) one state a line (terminal states skipped), columns in the action order L D R U."""
    head = "  state " + " ".join(f"{lab:>6}" for lab in mdp.action_labels)
    rows = [f"  {s:>5} " + " ".join(f"{q:6.2f}" for q in Q[s]) for s in range(mdp.n_states) if not mdp.terminal[s]]
    return "\n".join([head, *rows])


def arrows(mdp, pi: np.ndarray) -> str:
    text = format_policy(pi, mdp.action_labels)
    return " ".join("".join("." if mdp.terminal[r * 4 + c] else text[r * 4 + c] for c in range(4)) for r in range(4))


def main() -> int:
    lake = make_mdp("bellmanrl/FrozenLake-v0", map_name="4x4", is_slippery=True)

    mdp = lake.with_gamma(EVALUATION_GAMMA)
    pi = parse_policy(RANDOM_GENERATED, mdp)
    ev = evaluate_policy(mdp, pi, theta=1e-10, return_history=True)
    print(f"'random generated' policy {RANDOM_GENERATED} ({arrows(mdp, pi)}), gamma {EVALUATION_GAMMA:g}:")
    for k in (1, 2, 3):
        print(f"v_{k}:")
        print(grid(ev.history[k], "{:6.4f}"))
    print(f"v_pi (after {ev.iterations} sweeps):")
    print(grid(ev.V))

    mdp = lake.with_gamma(CAREFUL_GAMMA)
    careful = parse_policy(CAREFUL, mdp)
    v = evaluate_exact(mdp, careful)
    print(f"\n'Careful' {CAREFUL} ({arrows(mdp, careful)}), gamma {CAREFUL_GAMMA:g}: V_pi(start) = {v[0]:.4f}")
    print(grid(v))
    print("its Q table:")
    print(q_table(mdp, mdp.q_from_v(v)))
    step = improve_policy(mdp, v, careful, atol=IMPROVE_TOL)
    plus = step.policy
    changed = [int(s) for s in np.flatnonzero(plus != careful)]
    v_plus = evaluate_exact(mdp, plus)
    print(f"\n'Careful+' = greedy in Careful's Q: {format_policy(plus, ('L', 'D', 'R', 'U'))} ({arrows(mdp, plus)}), "
          f"states {changed} change; V_pi(start) = {v_plus[0]:.4f}")
    print(grid(v_plus))
    print("its Q table:")
    print(q_table(mdp, mdp.q_from_v(v_plus)))
    star = value_iteration(mdp, epsilon=1e-10)
    gap = float(np.max(np.abs(star.V - v_plus)))
    stable = not improve_policy(mdp, v_plus, plus, atol=IMPROVE_TOL).changed
    print(f"\nCareful+ is {'stable under improvement' if stable else 'NOT stable'}; "
          f"max |V_Careful+ - V*| = {gap:.1e} -> {'optimal' if gap < 1e-6 else 'NOT optimal'}")
    return 0 if gap < 1e-6 and stable else 1


if __name__ == "__main__":
    raise SystemExit(main())
