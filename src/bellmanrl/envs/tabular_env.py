"""A Gymnasium environment that samples its steps from a :class:`~bellmanrl.mdp.TabularMDP`.

Planning reads the model's arrays; this environment draws from the very same arrays
(:meth:`TabularMDP.sampling_arrays`), so a learner and a planner see one problem. Grid
models (``mdp.layout`` set) render as text and as RGB arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from bellmanrl.errors import ConfigError, PolicyError
from bellmanrl.mdp.layout import layout_of
from bellmanrl.mdp.model import TabularMDP

__all__ = ["TabularEnv", "render_ansi", "render_rgb"]

#: Cell colours of the RGB rendering, by layout character.
CELL_RGB = {
    "S": (200, 230, 255),
    "F": (180, 215, 245),
    ".": (235, 235, 235),
    "H": (20, 40, 90),
    "G": (255, 200, 40),
    "#": (90, 90, 90),
    "+": (90, 190, 90),
    "-": (220, 80, 70),
    "T": (160, 160, 200),
}
AGENT_RGB = (220, 30, 30)
GRID_RGB = (255, 255, 255)
WALL_RGB = (0, 0, 0)

Cell = tuple[int, int]


class TabularEnv(gymnasium.Env):
    """A finite environment whose every step is drawn from an exact :class:`TabularMDP`.

    ## Description
    The agent sits in one of ``S`` states; taking action ``a`` in state ``s`` moves it to ``s'``
    with probability ``P(s'|s,a)`` and pays the reward ``R(s,a,s')`` stored with that
    transition. The episode terminates on reaching a terminal state of the model.

    ## Spaces
    ``observation_space = Discrete(S)`` (the state index), ``action_space = Discrete(A)``.

    ## Starting state
    Drawn from ``mdp.initial`` with the generator seeded by ``reset(seed=...)``;
    ``reset(options={"state": s})`` starts in ``s`` instead (exploring starts), and
    :meth:`start_states` lists the states it accepts.

    ## Info
    ``{"prob": P(s'|s,a)}`` after a step (``{"prob": initial[s]}`` after a reset), as
    Gymnasium's toy-text environments report.

    ## Rendering
    ``"ansi"``: the grid as text with the agent's cell highlighted (for a model without a
    grid layout, one line naming the state); ``"rgb_array"``: an ``(H, W, 3)`` uint8 image.

    Parameters
    ----------
    mdp : TabularMDP
        The model to sample from; exposed as ``env.unwrapped.mdp``.
    render_mode : {None, "ansi", "rgb_array"}
    walls : sequence of ((row, col), (row, col)), optional
        Internal walls between adjacent cells, drawn in the RGB image.
    cell_px : int
        Side of one grid cell in the RGB image, in pixels.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        mdp: TabularMDP,
        render_mode: str | None = None,
        *,
        walls: Sequence[tuple[Cell, Cell]] = (),
        cell_px: int = 32,
    ) -> None:
        if not isinstance(mdp, TabularMDP):
            raise ConfigError(f"TabularEnv needs a TabularMDP, got {type(mdp).__name__}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.mdp = mdp
        self.render_mode = render_mode
        self.walls = tuple(walls)
        self.cell_px = int(cell_px)
        self.observation_space = spaces.Discrete(mdp.n_states)
        self.action_space = spaces.Discrete(mdp.n_actions)
        self._arr = mdp.sampling_arrays()
        self._prob = mdp.P_csr.data  # aligned with the sampling arrays (same CSR pattern)
        self.s: int = 0
        self.lastaction: int | None = None

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        arr = self._arr
        self.s = int(np.searchsorted(arr.initial_cumprob, self.np_random.random(), side="right"))
        self.s = min(self.s, self.mdp.n_states - 1)
        if options and "state" in options:  # an exploring start: begin in the state asked for
            s = options["state"]
            if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 0 <= int(s) < self.mdp.n_states:
                raise ConfigError(f"reset options['state'] must be a state index in 0..{self.mdp.n_states - 1}, got {s!r}")
            self.s = int(s)
        self.lastaction = None
        return self.s, {"prob": float(self.mdp.initial[self.s])}

    def step(self, action: int):
        a = int(action)
        if not 0 <= a < self.mdp.n_actions:
            raise PolicyError(f"action {action!r} is not in 0..{self.mdp.n_actions - 1}")
        arr = self._arr
        row = self.s * arr.n_actions + a
        lo, hi = int(arr.indptr[row]), int(arr.indptr[row + 1])
        k = min(lo + int(np.searchsorted(arr.cumprob[lo:hi], self.np_random.random(), side="right")), hi - 1)
        prob = self._prob[k]
        self.s = int(arr.indices[k])
        self.lastaction = a
        terminated = bool(arr.terminal[self.s])
        return self.s, float(arr.reward[k]), terminated, False, {"prob": float(prob)}

    def start_states(self) -> list[int]:
        """States an episode may start in with ``reset(options={"state": s})``: the non-terminal ones."""
        return [int(s) for s in np.flatnonzero(~self.mdp.terminal)]

    def render(self):
        if self.render_mode == "ansi":
            return render_ansi(self.mdp, self.s, self.lastaction)
        if self.render_mode == "rgb_array":
            return render_rgb(self.mdp, self.s, walls=self.walls, cell_px=self.cell_px)
        return None


# ---------------------------------------------------------------------- drawing
def render_ansi(mdp: TabularMDP, state: int, last_action: int | None = None) -> str:
    """Text picture: the grid one character a cell with ``state``'s cell highlighted.

    The first line names the last action, as Gymnasium's FrozenLake does. A model without a
    grid layout renders as one line naming the state.
    """
    head = f"  ({mdp.action_labels[last_action].capitalize()})\n" if last_action is not None else ""
    if mdp.layout is None:
        return f"{head}state {state} ({mdp.state_labels[state]})\n"
    lay = mdp.layout
    rows = [list(line) for line in lay.cells]
    r, c = (int(x) for x in lay.cell_of_state[state])
    rows[r][c] = gymnasium.utils.colorize(rows[r][c], "red", highlight=True)
    return head + "\n".join("".join(line) for line in rows) + "\n"


def render_rgb(mdp: TabularMDP, state: int | None, walls: Sequence[tuple[Cell, Cell]] = (), cell_px: int = 32) -> np.ndarray:
    """RGB picture ``(rows * cell_px, cols * cell_px, 3)``: coloured cells, the agent as a red disc.

    Pure NumPy (no pygame window): cells are coloured by their layout character
    (:data:`CELL_RGB`), separated by white grid lines, internal walls drawn black.
    """
    lay = layout_of(mdp)
    px = int(cell_px)
    img = np.zeros((lay.rows * px, lay.cols * px, 3), dtype=np.uint8)
    for r, line in enumerate(lay.cells):
        for c, ch in enumerate(line):
            img[r * px:(r + 1) * px, c * px:(c + 1) * px] = CELL_RGB.get(ch, CELL_RGB["."])
    img[::px, :] = GRID_RGB
    img[:, ::px] = GRID_RGB
    t = max(2, px // 10)
    for (r1, c1), (r2, c2) in walls:
        if r1 == r2:  # side by side: a vertical wall on the shared edge
            x = max(c1, c2) * px
            img[r1 * px:(r1 + 1) * px, max(0, x - t // 2):x + (t + 1) // 2] = WALL_RGB
        else:  # one above the other: a horizontal wall
            y = max(r1, r2) * px
            img[max(0, y - t // 2):y + (t + 1) // 2, c1 * px:(c1 + 1) * px] = WALL_RGB
    if state is not None:
        r, c = (int(x) for x in lay.cell_of_state[state])
        yy, xx = np.mgrid[0:px, 0:px]
        disc = (yy - px / 2 + 0.5) ** 2 + (xx - px / 2 + 0.5) ** 2 <= (0.3 * px) ** 2
        img[r * px:(r + 1) * px, c * px:(c + 1) * px][disc] = AGENT_RGB
    return img
