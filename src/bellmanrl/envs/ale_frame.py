"""An agent step's newest 84x84 frame from the palette indices of its last two screens, in two compiled calls.

DQN's preprocessing (``gymnasium.wrappers.AtariPreprocessing``) reads the grayscale screen of the
last two frames of a skip, takes their max and shrinks it with OpenCV's ``INTER_AREA``.
:class:`~bellmanrl.envs.ale_gray.GrayScreen` and :class:`~bellmanrl.envs.area_resize.AreaShrink`
give those bytes from the rows that changed, but as three compiled calls a step (14 arrays to one
of them: Numba's dispatch cost about 270 ns a call and 65 ns an array argument here) with passes
over whole screens in between (the copy of the unchanged gray rows, the max, its comparison with
the last max). :class:`IndexFrames` keeps everything a step needs in one NumPy record, one
argument whose fields the kernels name, and works only where something can have changed:

1. at the second-to-last frame, ``ale.getScreen`` (the palette indices) and :func:`second_last`:
   the 8-pixel words whose indices differ from that frame's of the last step are mapped to gray
   into ``screens[1]`` and marked. This cannot wait for the last frame: an index never seen is
   learned from ``getScreenGrayscale``, which only the current frame can answer;
2. at the last frame, ``ale.getScreen`` and :func:`last_frame`: the words whose indices changed
   since the last step, or whose second-to-last word did, are mapped, maxed into the pooled
   screen ``screens[0]`` and compared with it; where a pooled row changed, the horizontal sums
   of the destination columns its changed span of columns feeds are redone (kept a row,
   ``sums``), and only those columns of the destination rows it feeds are summed, OpenCV's way
   (:mod:`bellmanrl.envs.area_resize`), into the stack's newest slot after the stack shifted by
   one. The rest is left as it is: the newest slot held the shrink of the last pooled screen.
   Spans matter in Pong, whose paddles change many rows a few columns wide: 25.3 against 29.2 us
   a step outside the emulator with and without them, 31.4 against 36.3 in a second run
   (Breakout 19.9 against 20.3; 17 Dec 2026, load 1.9, alternately in one process).

Rows are compared as 8-byte words (an OR of XORs the compiler vectorizes), so the width must be a
multiple of 8 (the 2600's is 160). The frame a lost life's FIRE replaces is only pooled
(:meth:`IndexFrames.pool`); the uncommon steps (one that ends before its last two frames, a new
game's first screen) keep :class:`AtariPipeline <bellmanrl.envs.atari.AtariPipeline>`'s
:class:`~bellmanrl.envs.ale_gray.GrayScreen` and :class:`~bellmanrl.envs.area_resize.AreaShrink`
code on the same buffers, and :meth:`IndexFrames.written_elsewhere` makes the next frame redo
every row. Inside the pipeline (random Breakout steps, 17 Dec 2026, load 1.2-1.7, timers
included, four runs) ``getScreen`` took 1.4-3.2 us a call, :func:`second_last` 2.5-4.3 us and
:func:`last_frame` 5.6-8.0 us, where the two grayscale reads and the max-pool with the shrink
had taken 12 and 11 us.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from bellmanrl.envs.ale_gray import learn
from bellmanrl.envs.area_resize import AreaShrink, add_weighted, horizontal_sums, round_row

__all__ = ["IndexFrames", "last_frame", "second_last"]

#: :func:`last_frame` modes: shift the stack by one frame first; shrink into its newest slot.
SHIFT, SHRINK = 1, 2


def frame_record(height: int, width: int, shrink: AreaShrink, frame_stack: int) -> np.dtype:
    """The record :class:`IndexFrames` keeps; its fields name themselves in the kernels."""
    (dh, dw), slots = shrink.dst_shape, shrink.x_w.shape[0]
    return np.dtype([
        ("indices", np.uint8, (4, height, width)),  # last, second-to-last; the last step's last, second-to-last
        ("screens", np.uint8, (2, height, width)),  # AtariPreprocessing's buffers: the pooled max, the 2nd-to-last
        ("stack", np.uint8, (frame_stack, dh, dw)),
        ("words", np.uint8, (height, width // 8)),  # the second-to-last's 8-pixel words that changed
        ("rows", np.uint8, (height,)),  # a row of such words
        ("span", np.int64, (2, height)),  # first and last column of a pooled row changed since it was shrunk
        ("palette", np.uint8, (2, 256)),  # gray value of each index; whether it is known
        ("stale", np.int64),  # 1: every row redone (the screens were written elsewhere)
        ("x_src", np.int64, (slots, dw)), ("x_w", np.float32, (slots, dw)), ("x_span", np.int64, (2, width)),
        ("y_start", np.int64, (dh + 1,)), ("y_src", np.int64, shrink.y_src.shape), ("y_w", np.float32, shrink.y_w.shape),
        ("sums", np.float32, (height, dw)),  # each pooled row's horizontal sums, redone where it changed
        ("row", np.float32, (width,)), ("acc", np.float32, (dw,)),
    ], align=True)


class IndexFrames:
    """The record of :mod:`bellmanrl.envs.ale_frame` for one emulator, and the calls that read into it.

    ``screens`` and ``stack`` are views of the record: :class:`AtariPipeline
    <bellmanrl.envs.atari.AtariPipeline>` uses them as its own buffers, so the uncommon steps,
    written with NumPy and :class:`~bellmanrl.envs.area_resize.AreaShrink`, see what the kernels
    wrote and the other way round. ``palette`` is shared with the pipeline's
    :class:`~bellmanrl.envs.ale_gray.GrayScreen`.
    """

    def __init__(self, ale, shrink: AreaShrink, frame_stack: int):
        height, width = ale.getScreenDims()
        if width % 8 or shrink.src_shape != (height, width):
            raise ValueError(f"IndexFrames compares rows as 8-byte words of a {shrink.src_shape} screen, got {height}x{width}")
        self.ale = ale
        self.state = np.zeros(1, dtype=frame_record(height, width, shrink, frame_stack))
        field = lambda name: self.state[name][0]  # noqa: E731 - a view of the record's field
        for name in ("x_src", "x_w", "x_span", "y_start", "y_src", "y_w"):
            field(name)[...] = getattr(shrink, name)
        self.indices, self.screens, self.stack = field("indices"), field("screens"), field("stack")
        self.span, self.palette = field("span"), field("palette")
        self.written_elsewhere()  # nothing read yet
        self._gray = np.zeros((height, width), dtype=np.uint8)  # the emulator's gray screen, to learn from

    def read_second_last(self) -> None:
        """The second-to-last frame of a skip: its indices, its changed rows in gray into ``screens[1]``."""
        self.ale.getScreen(self.indices[1])
        if not second_last(self.state):
            self._learn(self.indices[1])
            second_last(self.state)

    def read_last(self) -> None:
        """The last frame of a skip: its indices only (:meth:`frame` or :meth:`pool` map them)."""
        self.ale.getScreen(self.indices[0])

    def frame(self, shift: bool) -> None:
        """After a whole skip: the pooled max into ``screens[0]``, the stack shifted (``shift``), its newest slot."""
        mode = SHRINK | SHIFT if shift else SHRINK
        if not last_frame(self.state, mode):
            self._learn_last(mode)

    def pool(self) -> None:
        """After a whole skip whose frame nobody reads: only the pooled max into ``screens[0]``
        (``AtariPreprocessing._get_obs``, the frame a lost life's FIRE replaces)."""
        if not last_frame(self.state, 0):
            self._learn_last(0)

    def written_elsewhere(self) -> None:
        """``screens`` or the newest stacked frame were written by other code (a new game, a skip
        ended early): every row is redone at the next frame, its horizontal sums with it."""
        self.span[0], self.span[1] = 0, self.screens.shape[2] - 1  # every column
        self.state["stale"] = 1

    def _learn_last(self, mode: int) -> None:
        self._learn(self.indices[0])
        last_frame(self.state, mode)

    def _learn(self, indices: np.ndarray) -> None:
        """An index never seen is on the current screen: learn the gray of all of its indices from the emulator."""
        self.ale.getScreenGrayscale(self._gray)
        learn(indices, self._gray, self.palette)


@njit(cache=True, nogil=True, boundscheck=False)
def _row_differs(words, i, j, y):
    """Whether row ``y`` of screens ``i`` and ``j`` differs (``words``: the indices as 8-byte words)."""
    diff = np.uint64(0)
    for w in range(words.shape[2]):
        diff |= words[i, y, w] ^ words[j, y, w]
    return diff != 0


@njit(cache=True, nogil=True, boundscheck=False)
def _known(indices, palette, x0, x1):
    """Whether the gray value of every index in ``indices[x0:x1]`` is known."""
    ok = np.uint8(1)
    for x in range(x0, x1):
        ok &= palette[1, indices[x]]
    return ok != 0


@njit(cache=True, nogil=True, boundscheck=False)
def second_last(state):
    """Map the second-to-last screen's changed words (``indices[1]`` against ``indices[3]``) to gray
    into ``screens[1]``, marking them in ``words`` and their rows in ``rows``; every whole row
    where ``stale``. False, at a word holding an index not known yet, with the words before it done
    (a second call goes on)."""
    s = state[0]
    indices, gray, palette, marks, changed = s.indices, s.screens[1], s.palette, s.words, s.rows
    words = indices.view(np.uint64)
    for y in range(indices.shape[1]):
        if s.stale:  # screens[1] was written elsewhere: the whole row (last_frame redoes all rows)
            if not _known(indices[1, y], palette, 0, indices.shape[2]):
                return False
            for x in range(indices.shape[2]):
                gray[y, x] = palette[0, indices[1, y, x]]
            words[3, y] = words[1, y]
            continue
        if not _row_differs(words, 1, 3, y):
            continue
        for w in range(words.shape[2]):
            if words[1, y, w] == words[3, y, w]:
                continue
            if not _known(indices[1, y], palette, 8 * w, 8 * w + 8):
                return False
            for x in range(8 * w, 8 * w + 8):
                gray[y, x] = palette[0, indices[1, y, x]]
            words[3, y, w] = words[1, y, w]
            marks[y, w] = 1
        changed[y] = 1
    return True


@njit(cache=True, nogil=True, boundscheck=False)
def last_frame(state, mode):
    """``screens[0] = max(screens[1], gray(indices[0]))`` by the words that changed, then the stack.

    A word is redone where the last screen's indices differ from the last step's
    (``indices[2]``) or where the second-to-last's changed (``words``), every word where
    ``stale``; the words whose max changed widen their row's ``span``. With ``SHIFT`` the stack
    moves up a frame; with ``SHRINK`` the spans are shrunk into its newest slot
    (:func:`_shrink_spans`). False, with nothing shifted or shrunk, at an index not known yet
    (learn it, call again: the words done stay done).
    """
    s = state[0]
    indices, pooled, second, palette, marks = s.indices, s.screens[0], s.screens[1], s.palette, s.words
    changed, span = s.rows, s.span
    words = indices.view(np.uint64)
    height, width = pooled.shape
    for y in range(height):
        if not (s.stale or changed[y] or _row_differs(words, 0, 2, y)):
            continue
        for w in range(words.shape[2]):
            moved = words[0, y, w] != words[2, y, w]
            if not (moved or marks[y, w] or s.stale):
                continue
            if (moved or s.stale) and not _known(indices[0, y], palette, 8 * w, 8 * w + 8):
                return False
            diff = np.uint8(0)
            for x in range(8 * w, 8 * w + 8):
                v = max(second[y, x], palette[0, indices[0, y, x]])
                diff |= v ^ pooled[y, x]
                pooled[y, x] = v
            if diff != 0:
                span[0, y] = min(span[0, y], 8 * w)
                span[1, y] = max(span[1, y], 8 * w + 7)
            words[2, y, w] = words[0, y, w]
            marks[y, w] = 0
        changed[y] = 0
    s.stale = 0
    stack = s.stack
    if mode & SHIFT:
        for i in range(stack.shape[0] - 1):
            stack[i] = stack[i + 1]
    if mode & SHRINK:
        _shrink_spans(s, pooled, stack[stack.shape[0] - 1])
    return True


@njit(cache=True, nogil=True, boundscheck=False)
def _shrink_spans(s, pooled, newest):
    """The horizontal sums of each pooled row's changed span redone, then in each destination row
    the columns they feed (OpenCV's float32 arithmetic, :mod:`bellmanrl.envs.area_resize`); the
    spans emptied."""
    span, x_span, sums, y_start, y_src, y_w = s.span, s.x_span, s.sums, s.y_start, s.y_src, s.y_w
    height, dw = sums.shape
    for y in range(height):
        if span[0, y] <= span[1, y]:
            horizontal_sums(pooled[y], s.x_src, s.x_w, s.row, sums[y], x_span[0, span[0, y]], x_span[1, span[1, y]] + 1)
    for dy in range(newest.shape[0]):
        j0, j1 = y_start[dy], y_start[dy + 1]
        d0, d1 = dw, 0
        for j in range(j0, j1):
            y = y_src[j]
            if span[0, y] <= span[1, y]:
                d0 = min(d0, x_span[0, span[0, y]])
                d1 = max(d1, x_span[1, span[1, y]] + 1)
        if d0 < d1:
            for j in range(j0, j1):
                add_weighted(s.acc, y_w[j], sums[y_src[j]], j == j0, d0, d1)
            round_row(s.acc, newest[dy], d0, d1)
    span[0, :] = pooled.shape[1]
    span[1, :] = -1
