"""Values and policies of a model as text: a grid of numbers and a grid of arrows.

A model with a :class:`~bellmanrl.mdp.layout.GridLayout` prints as its grid; any other model
prints one ``state  value`` (or ``state  action``) line per state, by its state labels.
"""

from __future__ import annotations

import numpy as np

__all__ = ["policy_table", "value_table"]


def value_table(mdp, V: np.ndarray, digits: int = 3) -> str:
    """Values on the grid (solid cells ``#``) with ``digits`` decimals, or one ``state  value`` line per state.

    ``bellmanrl solve`` prints its ``v_k`` tables with 4 decimals, enough for the lectures'
    hand-computed sweeps (0.5184).
    """
    lay = mdp.layout
    if lay is None:
        w = max(len(s) for s in mdp.state_labels)
        return "\n".join(f"  {lab:<{w}}  {v: .4f}" for lab, v in zip(mdp.state_labels, V))
    grid = lay.to_grid(V)
    cells = [["#" if np.isnan(x) else f"{x:.{digits}f}" for x in row] for row in grid]
    w = max(len(c) for row in cells for c in row)
    return "\n".join("  " + " ".join(c.rjust(w) for c in row) for row in cells)


def policy_table(mdp, res) -> str:
    """Arrows on the grid (terminal cells show their map letter or ``.``), or ``state  action`` lines."""
    from bellmanrl.mdp.policy import format_policy

    pol = np.asarray(res.policy, dtype=np.int64)
    note = ""
    if res.evaluated_policy is not None and not np.all(np.isin(res.evaluated_policy, (0.0, 1.0))):
        note = "  (stochastic policy evaluated; arrows show the greedy policy of its Q)"
    lay = mdp.layout
    if lay is None:
        w = max(len(s) for s in mdp.state_labels)
        body = "\n".join(f"  {lab:<{w}}  {mdp.action_labels[a]}" + (" (terminal)" if t else "")
                         for lab, a, t in zip(mdp.state_labels, pol, mdp.terminal))
        return body + ("\n" + note if note else "")
    glyphs = format_policy(pol, mdp.action_labels)
    rows = [["#"] * lay.cols for _ in range(lay.rows)]
    for s, (r, c) in enumerate(lay.cell_of_state):
        if mdp.terminal[s]:
            ch = lay.cells[r][c]
            rows[r][c] = ch if ch not in ".FS" else "."
        else:
            rows[r][c] = glyphs[s]
    return "\n".join("  " + " ".join(row) for row in rows) + ("\n" + note if note else "")
