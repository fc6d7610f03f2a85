"""Grid worlds as exact models: a general builder and the lecture's three presets.

:func:`gridworld_mdp` turns a map of characters into a :class:`~bellmanrl.mdp.TabularMDP`:
solid cells, terminal cells with their rewards, a living reward charged on every step
taken from a non-terminal cell, a noise model (the intended move succeeds with
``success_prob``, the rest is split between the two perpendicular moves), internal walls,
and "bumping into a wall or the edge leaves you in place".

Presets (each registered as its own id):

- :func:`russell_norvig_mdp` -- Russell & Norvig's 4x3 world (AIMA, Fig. 17.1).
- :func:`sutton_grid_mdp` -- Sutton & Barto's 4x4 grid (Example 4.1).
- :func:`robot_grid_mdp` -- the nine-location robot example, L1..L9 with walls and a goal.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from bellmanrl.envs.frozen_lake import ACTIONS, MOVES
from bellmanrl.envs.tabular_env import TabularEnv
from bellmanrl.errors import ConfigError
from bellmanrl.mdp.layout import GridLayout, map_rows
from bellmanrl.mdp.model import TabularMDP

__all__ = [
    "DEFAULT_TERMINAL_REWARDS",
    "GridWorldEnv",
    "RobotGrid3x3Env",
    "RussellNorvig4x3Env",
    "SuttonGrid4x4Env",
    "gridworld_mdp",
    "parse_grid",
    "robot_grid_mdp",
    "russell_norvig_mdp",
    "sutton_grid_mdp",
]

#: Reward on entering a terminal cell, by its character (``rewards=`` adds or overrides).
DEFAULT_TERMINAL_REWARDS: dict[str, float] = {"+": 1.0, "-": -1.0, "G": 1.0, "T": 0.0}
#: Characters of a free cell (``S`` is also a start cell) and of a solid cell.
FREE, START, SOLID = ".F", "S", "#"

Cell = tuple[int, int]


def parse_grid(grid: str | Sequence[str]) -> tuple[str, ...]:
    """Rows of a grid map: a sequence of strings, or one string split on ``/``, ``,``, ``;`` or newlines."""
    return map_rows(grid, "grid")


def _wall_set(walls: Iterable[Any], n_rows: int, n_cols: int) -> set[frozenset[Cell]]:
    out: set[frozenset[Cell]] = set()
    for w in walls:
        try:
            (r1, c1), (r2, c2) = ((int(x[0]), int(x[1])) for x in w)
        except (TypeError, ValueError, IndexError):
            raise ConfigError(f"a wall is a pair of cells ((row, col), (row, col)), got {w!r}") from None
        if abs(r1 - r2) + abs(c1 - c2) != 1:
            raise ConfigError(f"wall {w!r} does not separate two adjacent cells")
        for r, c in ((r1, c1), (r2, c2)):
            if not (0 <= r < n_rows and 0 <= c < n_cols):
                raise ConfigError(f"wall {w!r} names cell ({r}, {c}) outside the {n_rows}x{n_cols} grid")
        out.add(frozenset({(r1, c1), (r2, c2)}))
    return out


def gridworld_mdp(
    grid: str | Sequence[str] = ("...+", ".#.-", "S..."),
    rewards: Mapping[str, float] | None = None,
    living_reward: float = 0.0,
    success_prob: float = 1.0,
    walls: Iterable[Any] = (),
    gamma: float = 1.0,
    state_labels: Sequence[str] | None = None,
    name: str | None = None,
    terminal_utilities: bool = False,
) -> TabularMDP:
    """A grid world's exact model.

    Parameters
    ----------
    grid : rows of characters
        ``.`` or ``F`` free, ``S`` start (free; the initial distribution is uniform over the
        ``S`` cells, or over all non-terminal states when there is none), ``#`` solid (not a
        state), and terminal cells: any character with a reward in ``rewards`` (by default
        ``+`` 1, ``-`` -1, ``G`` 1, ``T`` 0).
    rewards : mapping of character to float, optional
        Rewards for entering terminal cells, merged over :data:`DEFAULT_TERMINAL_REWARDS`.
    living_reward : float
        Reward of every step taken from a non-terminal cell, the step into a terminal
        included (on top of the terminal's reward) -- Russell & Norvig's R(s).
    success_prob : float
        Probability the intended move happens; the two perpendicular moves share the rest.
    walls : iterable of ((row, col), (row, col))
        Internal walls between adjacent cells; a move across one bumps.
    gamma : float
        Discount (1 by default: these grids are episodic).
    state_labels : sequence of str, optional
        Names of the states (row by row over non-solid cells).
    name : str, optional
    terminal_utilities : bool
        Russell & Norvig's utility convention: a terminal cell keeps a fixed value equal to
        its reward (+1, -1, ...) and reaching it is discounted like any other move (the
        model's ``terminal_values``); entering it then pays only the living reward. Default
        False: terminal value 0, the terminal's reward paid on the way in.

    Notes
    -----
    Actions are Gymnasium's FrozenLake order: 0 left, 1 down, 2 right, 3 up. States are the
    non-solid cells numbered row by row. A move off the grid, into a solid cell or across a
    wall leaves the agent in place (and still costs the living reward). Terminal states
    are absorbing with reward 0 (value 0); their reward is paid on the way in.
    """
    cells = parse_grid(grid)
    table = dict(DEFAULT_TERMINAL_REWARDS)
    table.update({str(k): float(v) for k, v in (rewards or {}).items()})
    n_rows, n_cols = len(cells), len(cells[0])
    for r, row in enumerate(cells):
        for c, ch in enumerate(row):
            if ch not in FREE + START + SOLID and ch not in table:
                raise ConfigError(f"grid cell ({r}, {c}) is {ch!r}: not free (. F S), solid (#) or a terminal with a reward")
    p = float(success_prob)
    if not (0.0 <= p <= 1.0):
        raise ConfigError(f"success_prob must lie in [0, 1], got {p}")
    wall_set = _wall_set(walls, n_rows, n_cols)
    layout = GridLayout.row_major(cells, solid=SOLID)
    if layout.n_states == 0:
        raise ConfigError("grid has no states (every cell is solid)")
    S, A = layout.n_states, len(ACTIONS)
    index = {(int(r), int(c)): s for s, (r, c) in enumerate(layout.cell_of_state)}
    is_terminal = np.array([cells[r][c] in table and cells[r][c] not in FREE + START for r, c in index], dtype=bool)
    P = np.zeros((S, A, S))
    R = np.zeros((S, A, S))

    def target(r: int, c: int, b: int) -> int:
        r2, c2 = r + MOVES[b][0], c + MOVES[b][1]
        blocked = not (0 <= r2 < n_rows and 0 <= c2 < n_cols) or cells[r2][c2] == SOLID
        if blocked or frozenset({(r, c), (r2, c2)}) in wall_set:
            return index[(r, c)]
        return index[(r2, c2)]

    for (r, c), s in index.items():
        if is_terminal[s]:
            P[s, :, s] = 1.0
            continue
        for a in range(A):
            for b, prob in ((a, p), ((a - 1) % 4, (1 - p) / 2), ((a + 1) % 4, (1 - p) / 2)):
                if prob == 0.0:
                    continue
                s2 = target(r, c, b)
                P[s, a, s2] += prob
                r2, c2 = layout.cell_of_state[s2]
                entering = table[cells[r2][c2]] if is_terminal[s2] and not terminal_utilities else 0.0
                R[s, a, s2] = float(living_reward) + entering
    values = None
    if terminal_utilities:
        values = np.array([table[cells[r][c]] if is_terminal[s] else 0.0 for (r, c), s in index.items()])
    starts = np.array([cells[r][c] == START for r, c in index], dtype=np.float64)
    initial = starts / starts.sum() if starts.any() else None
    return TabularMDP(
        P,
        R,
        gamma,
        terminal=is_terminal,
        initial=initial,
        state_labels=state_labels,
        action_labels=ACTIONS,
        name=name or f"GridWorld {n_rows}x{n_cols}",
        layout=layout,
        terminal_values=values,
    )


# ---------------------------------------------------------------------- presets
RUSSELL_NORVIG_GRID = ("...+", ".#.-", "S...")


def russell_norvig_mdp(living_reward: float = -0.04, success_prob: float = 0.8, gamma: float = 1.0,
                       terminal_utilities: bool = False) -> TabularMDP:
    """Russell & Norvig's 4x3 world (AIMA 3rd ed., Fig. 17.1): utilities 0.812 ... 0.388 at gamma = 1.

    Four columns, three rows, a solid cell at column 2 row 2 (R&N coordinates, from the
    bottom left), terminals +1 at (4,3) and -1 at (4,2), start at (1,1). State labels are
    R&N's ``(x,y)`` coordinates. ``terminal_utilities=True`` is the book's own convention
    (terminals hold +1 and -1, reaching them is discounted): with ``living_reward=0`` and
    ``gamma=0.9`` value iteration gives the lecture's sweeps, U_2(3,3) = 0.72, U_3(3,3) = 0.7848.
    """
    cells = GridLayout.row_major(RUSSELL_NORVIG_GRID).cell_of_state
    labels = [f"({c + 1},{3 - r})" for r, c in cells]
    return gridworld_mdp(
        RUSSELL_NORVIG_GRID,
        living_reward=living_reward,
        success_prob=success_prob,
        gamma=gamma,
        state_labels=labels,
        name="Russell-Norvig 4x3",
        terminal_utilities=terminal_utilities,
    )


SUTTON_GRID = ("T...", "....", "....", "...T")


def sutton_grid_mdp(living_reward: float = -1.0, gamma: float = 1.0) -> TabularMDP:
    """Sutton & Barto's 4x4 grid (Example 4.1): states 0..15 row by row, corners 0 and 15 terminal.

    Every move pays ``living_reward`` (-1); moves are deterministic and bump at the edges.
    The equiprobable random policy has values 0 -14 -20 -22 / -14 -18 -20 -20 / ... at gamma = 1.
    """
    return gridworld_mdp(SUTTON_GRID, living_reward=living_reward, success_prob=1.0, gamma=gamma, name="Sutton 4x4")


#: The robot example's default internal walls (pairs of locations, L1..L9 row by row).
ROBOT_WALLS = ("L1-L4", "L4-L5", "L5-L6", "L6-L9")


def _location(text: Any) -> int:
    t = str(text).strip().upper()
    t = t[1:] if t.startswith("L") else t
    if not t.isdigit() or not 1 <= int(t) <= 9:
        raise ConfigError(f"robot locations are L1..L9, got {text!r}")
    return int(t) - 1


def _robot_walls(walls: Any) -> list[tuple[Cell, Cell]]:
    if isinstance(walls, str):
        walls = [w for w in walls.replace(";", ",").split(",") if w.strip()]
    out = []
    for w in walls:
        pair = w.replace("|", "-").split("-") if isinstance(w, str) else list(w)
        if len(pair) != 2:
            raise ConfigError(f"a robot wall joins two locations, like 'L1-L4'; got {w!r}")
        a, b = (_location(x) for x in pair)
        out.append((divmod(a, 3), divmod(b, 3)))
    return out


def robot_grid_mdp(
    walls: Any = ROBOT_WALLS,
    goal: str = "L9",
    start: str | None = None,
    goal_reward: float = 1.0,
    living_reward: float = 0.0,
    gamma: float = 0.9,
    terminal_utilities: bool = False,
) -> TabularMDP:
    """The robot example: nine locations L1..L9 (row by row, L1 top left), walls and a goal.

    Moves are deterministic; a move into a wall or off the grid leaves the robot in place.
    Entering the goal pays ``goal_reward`` and ends the episode; every other step pays
    ``living_reward``. Default walls separate L1|L4, L4|L5, L5|L6 and L6|L9, so the open
    passages are L1-L2-L3, L2-L5-L8, L3-L6, L4-L7, L7-L8-L9; default goal L9, as in the
    lecture notes (v(L8) = 1, v(L7) = 0.9, v(L2) = 0.81); gamma 0.9 so the values show
    discounting (V = 1, 0.9, 0.81, ... by distance to the goal). With
    ``terminal_utilities=True`` the goal instead holds the value ``goal_reward`` and reaching
    it is discounted, the notes' other reading (goal 1.11 so that its neighbour gets 1).

    Parameters
    ----------
    walls : iterable of "La-Lb" strings or pairs, or one comma-separated string
    goal : str
        Goal location, e.g. ``"L7"``.
    start : str, optional
        Start location; by default uniform over the locations other than the goal.
    terminal_utilities : bool
        Hold the goal at the value ``goal_reward`` (utility convention) instead of paying it on entry.
    """
    g = _location(goal)
    rows = [list("...") for _ in range(3)]
    gr, gc = divmod(g, 3)
    rows[gr][gc] = "G"
    if start is not None:
        s0 = _location(start)
        if s0 == g:
            raise ConfigError(f"robot start {start!r} is the goal")
        sr, sc = divmod(s0, 3)
        rows[sr][sc] = "S"
    return gridworld_mdp(
        ["".join(r) for r in rows],
        rewards={"G": goal_reward},
        living_reward=living_reward,
        success_prob=1.0,
        walls=_robot_walls(walls),
        gamma=gamma,
        state_labels=[f"L{i}" for i in range(1, 10)],
        name="Robot 3x3",
        terminal_utilities=terminal_utilities,
    )


# ---------------------------------------------------------------------- environments
class GridWorldEnv(TabularEnv):
    """A general grid world: solid cells, terminal rewards, living reward, slip noise, walls.

    ## Description
    The agent moves left, down, right or up on a grid of characters (see
    :func:`gridworld_mdp`): the intended move happens with ``success_prob``, otherwise one of
    the two perpendicular moves (half the rest each); bumping into an edge, a solid cell or
    a wall leaves it in place.

    ## Spaces
    Observation ``Discrete(S)``, the non-solid cells row by row; action ``Discrete(4)``:
    0 left, 1 down, 2 right, 3 up.

    ## Rewards
    ``living_reward`` on every step from a non-terminal cell, plus the terminal's reward
    on entering it.

    ## Episode end
    Terminated on entering a terminal cell; truncated by the time limit.

    ## Version history
    - v0: first version.
    """

    def __init__(self, render_mode: str | None = None, grid=("...+", ".#.-", "S..."), rewards=None,
                 living_reward: float = 0.0, success_prob: float = 1.0, walls=(), gamma: float = 1.0,
                 terminal_utilities: bool = False) -> None:
        mdp = gridworld_mdp(grid, rewards, living_reward, success_prob, walls, gamma,
                            terminal_utilities=terminal_utilities)
        super().__init__(mdp, render_mode=render_mode, walls=list(walls))


class RussellNorvig4x3Env(TabularEnv):
    """Russell & Norvig's 4x3 world: +1 and -1 exits, 0.8/0.1/0.1 moves, living reward -0.04.

    ## Description
    AIMA Fig. 17.1. Start bottom left; a solid cell in the middle; terminals +1 (top right)
    and -1 (below it). The intended move succeeds with 0.8; with 0.1 each the agent slips
    90 degrees left or right. Bumping leaves it in place.

    ## Rewards
    -0.04 on every step from a non-terminal cell (the step into a terminal included), plus
    +1 or -1 on entering a terminal. At gamma = 1 the optimal values are R&N's utilities.
    ``terminal_utilities=True``: the book's convention instead, the terminals hold +1 and -1
    and entering one pays only the living reward (the env then pays ``gamma * U`` on entry,
    so that sampled returns equal the model's values).

    ## Version history
    - v0: first version.
    """

    def __init__(self, render_mode: str | None = None, living_reward: float = -0.04, success_prob: float = 0.8,
                 gamma: float = 1.0, terminal_utilities: bool = False) -> None:
        super().__init__(russell_norvig_mdp(living_reward, success_prob, gamma, terminal_utilities),
                         render_mode=render_mode)


class SuttonGrid4x4Env(TabularEnv):
    """Sutton & Barto's 4x4 grid: corners 0 and 15 terminal, -1 per move, deterministic.

    ## Description
    Example 4.1 of Sutton & Barto (2018). States 0..15 row by row; the two opposite
    corners are terminal. Moves off the grid leave the state unchanged.

    ## Starting state
    Uniform over the 14 non-terminal states.

    ## Version history
    - v0: first version.
    """

    def __init__(self, render_mode: str | None = None, living_reward: float = -1.0, gamma: float = 1.0) -> None:
        super().__init__(sutton_grid_mdp(living_reward, gamma), render_mode=render_mode)


class RobotGrid3x3Env(TabularEnv):
    """The robot example: nine locations L1..L9, internal walls, one goal, deterministic moves.

    ## Description
    Locations L1..L9 row by row (L1 top left). Default walls L1|L4, L4|L5, L5|L6, L6|L9,
    default goal L9 (reward 1), gamma 0.9: the lecture notes' variant, v(L8) = 1,
    v(L7) = 0.9, v(L2) = 0.81. See :func:`robot_grid_mdp`.

    ## Version history
    - v0: first version. The default goal moved from L7 to L9 to match the notes.
    """

    def __init__(self, render_mode: str | None = None, walls: Any = ROBOT_WALLS, goal: str = "L9",
                 start: str | None = None, goal_reward: float = 1.0, living_reward: float = 0.0,
                 gamma: float = 0.9, terminal_utilities: bool = False) -> None:
        mdp = robot_grid_mdp(walls, goal, start, goal_reward, living_reward, gamma, terminal_utilities)
        super().__init__(mdp, render_mode=render_mode, walls=_robot_walls(walls))
