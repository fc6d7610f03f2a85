"""Where the states of a grid model sit on the grid, for text, heatmaps and arrows.

A :class:`GridLayout` is optional metadata of a :class:`~bellmanrl.mdp.TabularMDP`
(``mdp.layout``): the model's math never reads it, pictures and printouts do.
:func:`map_rows` reads the text maps (``"SFFF/FHFH/..."``) grid environments are built from.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bellmanrl.validation import need


def map_rows(grid: str | Sequence[Any], what: str = "grid", row_text: Callable[[Any], str] = str) -> tuple[str, ...]:
    """Rows of a text map: a sequence of rows, or one string split on ``/``, ``,``, ``;`` or newlines.

    ``row_text`` turns one given row into its string (Gymnasium's maps are byte arrays). The rows
    must be there and of equal length; errors name the map as ``what``
    (:class:`~bellmanrl.errors.ConfigError`: a map is configuration).
    """
    if isinstance(grid, str):
        for sep in "/,;":
            grid = grid.replace(sep, "\n")
        rows = tuple(r.strip() for r in grid.splitlines() if r.strip())
    else:
        rows = tuple(row_text(r) for r in grid)
    need(len(rows) > 0, f"{what} map is empty")
    need(len({len(r) for r in rows}) == 1, f"{what} map rows must have equal lengths, got {[len(r) for r in rows]}")
    return rows


@dataclass(frozen=True)
class GridLayout:
    """Placement of states on a ``rows x cols`` grid.

    Parameters
    ----------
    rows, cols : int
        Grid size.
    cell_of_state : numpy.ndarray
        ``(S, 2)`` integer array: row and column of every state (row 0 is the top).
    cells : tuple of str
        One string per grid row, one character per cell, describing it for pictures:
        ``S`` start, ``F`` or ``.`` free, ``H`` hole, ``G`` goal, ``#`` solid (no state),
        ``+``/``-`` positive/negative terminal, ``T`` other terminal.
    """

    rows: int
    cols: int
    cell_of_state: np.ndarray
    cells: tuple[str, ...]

    def __post_init__(self) -> None:
        cos = np.asarray(self.cell_of_state, dtype=np.int64)
        object.__setattr__(self, "cell_of_state", cos)
        if cos.ndim != 2 or cos.shape[1] != 2:
            raise ValueError("cell_of_state must have shape (S, 2)")
        if len(self.cells) != self.rows or any(len(r) != self.cols for r in self.cells):
            raise ValueError(f"cells must be {self.rows} strings of {self.cols} characters")

    @property
    def n_states(self) -> int:
        """Number of states placed on the grid."""
        return int(self.cell_of_state.shape[0])

    def state_at(self, row: int, col: int) -> int | None:
        """The state in a cell, or ``None`` for a solid cell."""
        hit = np.flatnonzero((self.cell_of_state[:, 0] == row) & (self.cell_of_state[:, 1] == col))
        return int(hit[0]) if hit.size else None

    def to_grid(self, values: np.ndarray, fill: float = np.nan) -> np.ndarray:
        """Place per-state ``values`` on a ``(rows, cols)`` array; solid cells get ``fill``."""
        grid = np.full((self.rows, self.cols), fill, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64)
        grid[self.cell_of_state[:, 0], self.cell_of_state[:, 1]] = v
        return grid

    @classmethod
    def row_major(cls, cells: list[str] | tuple[str, ...], solid: str = "#") -> "GridLayout":
        """States numbered row by row over every non-solid cell (FrozenLake's numbering)."""
        cells = tuple(cells)
        coords = [(r, c) for r, line in enumerate(cells) for c, ch in enumerate(line) if ch not in solid]
        return cls(len(cells), len(cells[0]), np.array(coords, dtype=np.int64).reshape(-1, 2), cells)


def layout_of(mdp) -> GridLayout:
    """The grid a model's pictures use: its ``layout``, or, without one, its states in one row.

    ``mdp`` is anything with ``layout`` and ``n_states`` (a :class:`~bellmanrl.mdp.TabularMDP`).
    """
    if mdp.layout is not None:
        return mdp.layout
    S = int(mdp.n_states)
    return GridLayout(1, S, np.stack([np.zeros(S, dtype=np.int64), np.arange(S)], axis=1), ("." * S,))
