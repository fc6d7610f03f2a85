"""FrozenLake as an exact model: the same dynamics as Gymnasium's ``FrozenLake-v1``, typed and validated.

:func:`frozen_lake_mdp` builds the :class:`~bellmanrl.mdp.TabularMDP`; :class:`FrozenLakeEnv`
samples from it. A test builds Gymnasium's ``P`` table for the same map and checks that the
two models are equal array for array.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from bellmanrl.envs.tabular_env import TabularEnv
from bellmanrl.errors import ConfigError
from bellmanrl.mdp.layout import GridLayout, map_rows
from bellmanrl.mdp.model import AUTO_SPARSE_ENTRIES, TabularMDP
from bellmanrl.validation import need

__all__ = ["ACTIONS", "MAPS", "FrozenLakeEnv", "frozen_lake_mdp", "frozen_lake_steps", "parse_desc", "random_map"]

#: Gymnasium's action order.
ACTIONS = ("left", "down", "right", "up")
#: Row and column change of each action.
MOVES = ((0, -1), (1, 0), (0, 1), (-1, 0))

#: The two maps of Gymnasium (``gymnasium.envs.toy_text.frozen_lake.MAPS``).
MAPS: dict[str, tuple[str, ...]] = {
    "4x4": ("SFFF", "FHFH", "FFFH", "HFFG"),
    "8x8": (
        "SFFFFFFF",
        "FFFFFFFF",
        "FFFHFFFF",
        "FFFFFHFF",
        "FFFHFFFF",
        "FHHFFFHF",
        "FHFFHFHF",
        "FFFHFFFG",
    ),
}

#: Attempts :func:`random_map` makes before it gives up on a too-holey ``p``.
MAX_MAP_ATTEMPTS = 10_000


def _solvable(board: np.ndarray) -> bool:
    """Whether a path of non-hole cells joins the start (0, 0) to a goal (4-neighbour search)."""
    n_rows, n_cols = board.shape
    seen, stack = {(0, 0)}, [(0, 0)]
    while stack:
        r, c = stack.pop()
        if board[r, c] == "G":
            return True
        for dr, dc in MOVES:
            r2, c2 = r + dr, c + dc
            if 0 <= r2 < n_rows and 0 <= c2 < n_cols and (r2, c2) not in seen and board[r2, c2] != "H":
                seen.add((r2, c2))
                stack.append((r2, c2))
    return False


def random_map(size: int = 8, p: float = 0.8, seed: int = 0) -> tuple[str, ...]:
    """A random solvable ``size x size`` map: each cell frozen with probability ``p``, else a hole.

    Start top-left, goal bottom-right; boards are redrawn until a path joins them. It draws
    exactly as Gymnasium's ``generate_random_map(size, p, seed)`` does (the same generator and
    the same calls), so one seed gives the same map in both libraries.

    Raises
    ------
    ConfigError
        For ``size < 2``, ``p`` outside (0, 1], or no solvable board in ``MAX_MAP_ATTEMPTS`` draws.
    """
    size = int(size)
    if size < 2:
        raise ConfigError(f"random FrozenLake map needs size >= 2, got {size}")
    from bellmanrl.resources import check_memory

    # the sparse model: size^2 states x 4 moves x up to 3 outcomes, each with its probability,
    # reward and index in the CSR matrices and in the arrays that build them (~64 bytes)
    check_memory(64.0 * 12 * float(size) ** 2, f"a random {size}x{size} FrozenLake model")
    p = float(p)
    if not (0.0 < p <= 1.0):
        raise ConfigError(f"random FrozenLake map needs 0 < p <= 1 (probability a cell is frozen), got {p}")
    rng = np.random.default_rng(seed)
    for _ in range(MAX_MAP_ATTEMPTS):
        board = rng.choice(["F", "H"], (size, size), p=[p, 1 - p])
        board[0][0] = "S"
        board[-1][-1] = "G"
        if _solvable(board):
            return tuple("".join(row) for row in board)
    raise ConfigError(f"no solvable {size}x{size} map with p={p} in {MAX_MAP_ATTEMPTS} draws; raise p")


def _row_text(row) -> str:
    if isinstance(row, bytes):
        return row.decode()
    if isinstance(row, str):
        return row
    return "".join(x.decode() if isinstance(x, bytes) else str(x) for x in row)  # Gymnasium's byte arrays


def parse_desc(desc: str | Sequence[str]) -> tuple[str, ...]:
    """A map as rows of ``S F H G``: a sequence of strings, or one string split on ``, / ;`` or newlines."""
    need(isinstance(desc, (str, Sequence)) or hasattr(desc, "__array__"),
         f"FrozenLake map must be rows of S F H G (a string or a list of strings), got {desc!r}")
    rows = map_rows(desc, "FrozenLake", row_text=_row_text)
    for i, row in enumerate(rows):
        bad = set(row) - set("SFHG")
        if bad:
            raise ConfigError(f"FrozenLake map row {i} has {''.join(sorted(bad))!r}; cells are S, F, H, G")
    if not any("S" in r for r in rows):
        raise ConfigError("FrozenLake map has no start cell 'S'")
    return rows


def _resolve_map(desc, map_name, size, p, map_seed) -> tuple[str, ...]:
    random = desc is None and (map_name is None or map_name == "random")
    if not random and (size, p, map_seed) != (8, 0.8, 0):
        # size, p and map_seed shape a random map only: given with a fixed map they would be ignored
        raise ConfigError("size, p and map_seed apply to map_name='random' only; "
                          f"this map is {'desc' if desc is not None else repr(map_name)}")
    if desc is not None:
        return parse_desc(desc)
    if random:
        return random_map(size, p, map_seed)
    if map_name not in MAPS:
        raise ConfigError(f"unknown FrozenLake map_name {map_name!r}; use '4x4', '8x8', 'random' or give desc")
    return MAPS[map_name]


def frozen_lake_mdp(
    desc: str | Sequence[str] | None = None,
    map_name: str | None = "4x4",
    is_slippery: bool = True,
    success_rate: float = 1.0 / 3.0,
    reward_schedule: Sequence[float] = (1.0, 0.0, 0.0),
    size: int = 8,
    p: float = 0.8,
    map_seed: int = 0,
    gamma: float = 1.0,
) -> TabularMDP:
    """The exact FrozenLake model, equal to Gymnasium's ``FrozenLake-v1`` for the same map.

    Parameters
    ----------
    desc : rows of ``S F H G``, optional
        A custom map (wins over ``map_name``); one string with ``,`` between rows also works.
    map_name : {"4x4", "8x8", "random", None}
        Gymnasium's maps, or a random solvable map (``None`` too, as in Gymnasium).
    is_slippery : bool
        Slippery ice: the intended move with ``success_rate``, each perpendicular move with
        ``(1 - success_rate) / 2`` (1/3 each by default).
    success_rate : float
        Probability the intended move happens on slippery ice.
    reward_schedule : (goal, hole, frozen)
        Reward on entering a goal, a hole, any other cell (Gymnasium's ``(1, 0, 0)``).
    size, p, map_seed : int, float, int
        Random maps only: side length, probability a cell is frozen, seed of the map.
    gamma : float
        Discount; 1 by default as in the lecture's episodic examples.

    Notes
    -----
    States are cells numbered row by row (``s = row * ncol + col``); actions 0 left, 1 down,
    2 right, 3 up. Holes and goals are terminal: their rows are self-loops with reward 0, as
    in Gymnasium's table. Moving off the edge leaves the agent in place.
    """
    cells = _resolve_map(desc, map_name, size, p, map_seed)
    sr = float(success_rate)
    if not (0.0 <= sr <= 1.0):
        raise ConfigError(f"success_rate must lie in [0, 1], got {sr}")
    sched = tuple(float(x) for x in reward_schedule)
    if len(sched) != 3:
        raise ConfigError(f"reward_schedule is (goal, hole, frozen), got {reward_schedule!r}")
    board = np.array([list(r) for r in cells])
    n_rows, n_cols = board.shape
    S, A = n_rows * n_cols, 4
    flat = board.ravel()
    terminal = np.isin(flat, ["G", "H"])
    # Reward of entering each cell: reward_schedule is (goal, hole, anything else), as in Gymnasium.
    enter_reward = np.where(flat == "G", sched[0], np.where(flat == "H", sched[1], sched[2]))

    # Every (s, a) and each move b it may turn into, with its probability (vectorized over cells).
    s_idx = np.arange(S)
    r0, c0 = np.divmod(s_idx, n_cols)
    a_idx = np.arange(A)
    if is_slippery:
        turns = np.stack([(a_idx - 1) % 4, a_idx, (a_idx + 1) % 4], axis=1)  # (A, 3)
        probs = np.array([(1.0 - sr) / 2.0, sr, (1.0 - sr) / 2.0])
    else:
        turns = a_idx[:, None]
        probs = np.array([1.0])
    dr = np.array([m[0] for m in MOVES])[turns]  # (A, K)
    dc = np.array([m[1] for m in MOVES])[turns]
    r2 = np.clip(r0[:, None, None] + dr[None], 0, n_rows - 1)  # (S, A, K): off the edge -> stay
    c2 = np.clip(c0[:, None, None] + dc[None], 0, n_cols - 1)
    s2 = r2 * n_cols + c2
    p = np.broadcast_to(probs, s2.shape).copy()
    s2[terminal] = s_idx[terminal, None, None]  # holes and goals: absorbing self-loops ...
    p[terminal] = 0.0
    p[terminal, :, 0] = 1.0
    rows = np.broadcast_to((s_idx[:, None] * A + a_idx[None, :])[:, :, None], s2.shape)
    keep = p > 0
    P = sp.csr_matrix((p[keep], (rows[keep], s2[keep])), shape=(S * A, S))  # duplicates (bumps) are summed
    P.sort_indices()
    reward = enter_reward[P.indices]
    reward[np.repeat(terminal, A)[np.repeat(np.arange(S * A), np.diff(P.indptr))]] = 0.0  # ... with reward 0
    R = sp.csr_matrix((reward, P.indices.copy(), P.indptr.copy()), shape=(S * A, S))
    if S * A * S <= AUTO_SPARSE_ENTRIES:
        P = P.toarray().reshape(S, A, S)
        R = R.toarray().reshape(S, A, S)
    initial = (flat == "S").astype(np.float64)
    initial /= initial.sum()
    name = f"FrozenLake {n_rows}x{n_cols}" + (" slippery" if is_slippery else "")
    return TabularMDP(
        P,
        R,
        gamma,
        terminal=terminal,
        initial=initial,
        action_labels=ACTIONS,
        name=name,
        layout=GridLayout.row_major(cells),
    )


def frozen_lake_steps(**kwargs) -> int:
    """Time limit as Gymnasium sets it: 100 steps for maps up to 4x4, 200 up to 8x8, 3 a cell beyond."""
    cells = _resolve_map(
        kwargs.get("desc"), kwargs.get("map_name", "4x4"), kwargs.get("size", 8), kwargs.get("p", 0.8), kwargs.get("map_seed", 0)
    )
    n = len(cells) * len(cells[0])
    if n <= 16:
        return 100
    if n <= 64:
        return 200
    return int(math.ceil(3 * n))


class FrozenLakeEnv(TabularEnv):
    """Cross a frozen lake from start to goal without falling into a hole (Gymnasium's FrozenLake, exact model).

    ## Description
    The agent starts on ``S`` and walks on frozen cells ``F`` toward the goal ``G``; holes ``H``
    end the episode. On slippery ice the agent moves in the intended direction or in one
    of the two perpendicular directions, 1/3 each; moving off the edge leaves it in place.

    ## Spaces
    Observation ``Discrete(nrow * ncol)`` (``row * ncol + col``); action ``Discrete(4)``:
    0 left, 1 down, 2 right, 3 up.

    ## Rewards
    1 on reaching the goal, 0 otherwise (``reward_schedule`` changes this).

    ## Episode end
    Terminated in a hole or the goal; truncated by the registered time limit (100 steps for
    4x4, 200 for 8x8 through :func:`bellmanrl.envs.make`).

    ## Arguments
    See :func:`frozen_lake_mdp`; ``render_mode`` is ``"ansi"`` or ``"rgb_array"``.

    ## Version history
    - v0: first version; dynamics equal to Gymnasium's ``FrozenLake-v1`` (Gymnasium 1.x).
    """

    def __init__(self, render_mode: str | None = None, desc=None, map_name: str | None = "4x4", is_slippery: bool = True,
                 success_rate: float = 1.0 / 3.0, reward_schedule: Sequence[float] = (1.0, 0.0, 0.0),
                 size: int = 8, p: float = 0.8, map_seed: int = 0, gamma: float = 1.0) -> None:
        mdp = frozen_lake_mdp(desc, map_name, is_slippery, success_rate, reward_schedule, size, p, map_seed, gamma)
        super().__init__(mdp, render_mode=render_mode)
        self.desc = np.asarray(mdp.layout.cells, dtype="c")
        self.nrow, self.ncol = mdp.layout.rows, mdp.layout.cols
