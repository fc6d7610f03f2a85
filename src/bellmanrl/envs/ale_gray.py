"""ALE's grayscale screen, converted from its palette indices only in the rows that changed.

``ALEInterface.getScreenGrayscale`` maps every pixel of the screen's palette indices through the
console's grayscale palette; DQN's preprocessing reads it for the last two frames of each skip,
and here those two reads took 37 of the 536 us of CPU an agent step of Breakout cost
(``getScreenGrayscale`` 18 us a call, ``getScreen``, the indices alone, 1.7 us; 16 Dec 2026).
Consecutive Atari frames differ in a few rows (a ball, a paddle, a score), so
:class:`GrayScreen` reads the indices, copies the gray rows of the last read where a row's
indices are the same, and maps only the rows that changed, through a palette it learns from the
emulator itself: the first time an index is seen, the whole screen is read with
``getScreenGrayscale`` (the frame is still the current one) and every index on it recorded. A
pixel's gray value is a function of its palette index alone (ALE's ``ColourPalette``), so the
result equals ``getScreenGrayscale`` byte for byte; ``tests/test_atari.py`` checks it on games
played with both. Since 17 Dec 2026 the pipeline reads the two screens of a whole skip through
:mod:`bellmanrl.envs.ale_frame` (the same idea, word by word, fused with the max and the
shrink); :class:`GrayScreen` reads a new game's first screen, sharing its palette, and every
screen where that module does not apply.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["GrayScreen"]


class GrayScreen:
    """Reads ``ale``'s screen as grayscale into a ``(height, width)`` uint8 array (:meth:`read`).

    Rows are compared and copied as 8-byte words (a width that is a multiple of 8, as the
    2600's 160 is; :meth:`read` falls back to ``getScreenGrayscale`` otherwise). ``screens``
    holds the indices just read, those of the last read and its gray values; ``palette`` the
    gray value of each index and, in its second row, whether it is known yet (pass one to share
    what is learned with another reader of the same emulator, as :class:`AtariPipeline
    <bellmanrl.envs.atari.AtariPipeline>` does with :mod:`bellmanrl.envs.ale_frame`).
    """

    def __init__(self, ale, palette: np.ndarray | None = None):
        self.ale = ale
        height, width = ale.getScreenDims()
        self.screens = np.zeros((3, height, width), dtype=np.uint8)
        self.indices = self.screens[0]
        self.palette = np.zeros((2, 256), dtype=np.uint8) if palette is None else palette
        self.words = width % 8 == 0
        self.fresh = True  # no screen read yet: nothing to reuse

    def read(self, out: np.ndarray) -> np.ndarray:
        """``ale.getScreenGrayscale(out)``, by the rows that changed since the last read."""
        if not self.words:
            self.ale.getScreenGrayscale(out)
            return out
        self.ale.getScreen(self.indices)
        if self.fresh or not gray_rows(self.screens, self.palette, out):
            self.ale.getScreenGrayscale(out)  # an index not seen before: learn it from the emulator
            learn(self.indices, out, self.palette)
            self.screens[1], self.screens[2] = self.indices, out  # this read becomes the last
            self.fresh = False
        return out


@njit(cache=True, nogil=True, boundscheck=False)
def gray_rows(screens, palette, out):
    """Gray ``out`` from the indices ``screens[0]``: rows equal to the last read's (``screens[1]``)
    copied from its gray ``screens[2]``, the others mapped through ``palette``; ``screens[1:]``
    then hold this read. False (nothing kept) at an index not known yet."""
    indices, last_gray = screens[0], screens[2]
    words = screens.view(np.uint64)
    indices_w, last_indices_w, last_gray_w = words[0], words[1], words[2]
    out_w = out.view(np.uint64)
    gray_of, known = palette[0], palette[1]
    height, width = indices.shape
    for y in range(height):
        same = True
        for w in range(indices_w.shape[1]):
            if indices_w[y, w] != last_indices_w[y, w]:
                same = False
                break
        if same:
            for w in range(indices_w.shape[1]):
                out_w[y, w] = last_gray_w[y, w]
            continue
        for x in range(width):
            if not known[indices[y, x]]:
                return False
        for x in range(width):
            g = gray_of[indices[y, x]]
            out[y, x] = g
            last_gray[y, x] = g
        for w in range(indices_w.shape[1]):
            last_indices_w[y, w] = indices_w[y, w]
    return True


@njit(cache=True, nogil=True, boundscheck=False)
def learn(indices, gray, palette):
    """Record the gray value of every index on a screen read whole: ``indices`` and the emulator's ``gray``."""
    height, width = indices.shape
    for y in range(height):
        for x in range(width):
            v = indices[y, x]
            palette[0, v] = gray[y, x]
            palette[1, v] = 1
