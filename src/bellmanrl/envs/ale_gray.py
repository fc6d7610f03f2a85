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
played with both.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["GrayScreen"]


class GrayScreen:
    """Reads ``ale``'s screen as grayscale into a ``(height, width)`` uint8 array (:meth:`read`).

    Rows are compared and copied as 8-byte words (a width that is a multiple of 8, as the
    2600's 160 is; :meth:`read` falls back to ``getScreenGrayscale`` otherwise).
    """

    def __init__(self, ale):
        self.ale = ale
        height, width = ale.getScreenDims()
        self.indices = np.zeros((height, width), dtype=np.uint8)
        self.last_indices = np.zeros((height, width), dtype=np.uint8)
        self.last_gray = np.zeros((height, width), dtype=np.uint8)
        self.palette = np.zeros(256, dtype=np.uint8)
        self.known = np.zeros(256, dtype=np.bool_)
        self.words = width % 8 == 0
        if self.words:
            self._views = (self.indices.view(np.uint64), self.last_indices.view(np.uint64),
                           self.last_gray.view(np.uint64))
        self.fresh = True  # no screen read yet: nothing to reuse

    def read(self, out: np.ndarray) -> np.ndarray:
        """``ale.getScreenGrayscale(out)``, by the rows that changed since the last read."""
        if not self.words:
            self.ale.getScreenGrayscale(out)
            return out
        self.ale.getScreen(self.indices)
        if self.fresh or not gray_rows(self.indices, self.last_indices, self.last_gray, self.palette, self.known,
                                       out, *self._views, out.view(np.uint64)):
            self.ale.getScreenGrayscale(out)  # an index not seen before: learn it from the emulator
            learn(self.indices, out, self.last_indices, self.last_gray, self.palette, self.known)
            self.fresh = False
        return out


@njit(cache=True, nogil=True, boundscheck=False)
def gray_rows(indices, last_indices, last_gray, palette, known, out, indices_w, last_indices_w, last_gray_w, out_w):
    """Gray ``out`` from ``indices``: rows equal to ``last_indices`` copied from ``last_gray``, the others
    mapped through ``palette``; ``last_*`` then hold this screen. False (nothing kept) at an unknown index.
    The ``*_w`` arguments are the same arrays seen as 8-byte words, for comparing and copying rows."""
    height, width = indices.shape
    n_words = indices_w.shape[1]
    for y in range(height):
        same = True
        for w in range(n_words):
            if indices_w[y, w] != last_indices_w[y, w]:
                same = False
                break
        if same:
            for w in range(n_words):
                out_w[y, w] = last_gray_w[y, w]
            continue
        for x in range(width):
            if not known[indices[y, x]]:
                return False
        for x in range(width):
            g = palette[indices[y, x]]
            out[y, x] = g
            last_gray[y, x] = g
        for w in range(n_words):
            last_indices_w[y, w] = indices_w[y, w]
    return True


@njit(cache=True, nogil=True, boundscheck=False)
def learn(indices, gray, last_indices, last_gray, palette, known):
    """Record the gray value of every index on a screen read whole; it becomes the last read."""
    height, width = indices.shape
    for y in range(height):
        for x in range(width):
            v = indices[y, x]
            palette[v] = gray[y, x]
            known[v] = True
            last_indices[y, x] = v
            last_gray[y, x] = gray[y, x]
