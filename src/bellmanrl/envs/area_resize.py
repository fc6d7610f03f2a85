"""OpenCV's ``INTER_AREA`` shrinking of the max of two screens, as one compiled kernel.

DQN's preprocessing (Mnih et al. 2015) takes the pixel-wise max of the last two frames of a skip
and shrinks it to 84x84 with ``cv2.resize(..., interpolation=cv2.INTER_AREA)``
(``gymnasium.wrappers.AtariPreprocessing``, Stable-Baselines3's ``WarpFrame``). For a 210x160
screen that call took 52 of the 536 us of CPU an agent step of Breakout cost (16 Dec 2026);
:func:`area_max` gives the same bytes with the max folded in, in about 0.6 of the time of
``np.maximum`` plus ``cv2.resize`` when both are timed alone, about 0.8 inside the pipeline, where
the emulator's frames have cooled the caches (alternately in one process, 16 Dec 2026). Its
row arithmetic (:func:`horizontal_sums`, :func:`add_weighted`, :func:`round_row`) is shared with
:mod:`bellmanrl.envs.ale_frame`, which shrinks the frames of whole skips; :func:`area_max` does
the other steps' frames (a game's last step, a new game's first frame).

"The same bytes" is meant to the bit. OpenCV's area resampling (``resizeArea_`` in
``imgproc/src/resize.cpp``) for a non-integer scale builds, per axis, a table of
``(destination, source, weight)`` rows (``computeResizeAreaTab``, in double precision, weights
rounded to float32); each destination pixel is then

    out[dy, dx] = round_half_even( sum_j  beta_j * ( sum_k  alpha_k * src[y_j, x_k] ) )

with the inner (horizontal) sums taken first, both in float32, left to right. :func:`area_tab`
builds the same tables with the same double arithmetic and :func:`area_max` adds the same
float32 products in the same order, so the rounding is the same everywhere; ``tests/test_atari.py``
compares the two on random and on real screens. Integer scales (OpenCV's averaging fast path) and
enlargements (bilinear in OpenCV) are other algorithms: :func:`supported` says no and the caller
uses ``cv2.resize``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["AreaShrink", "add_weighted", "area_max", "area_tab", "horizontal_sums", "round_row", "shrink_row",
           "supported"]


def supported(src_size: int, dst_size: int) -> bool:
    """Whether shrinking one axis of ``src_size`` pixels to ``dst_size`` takes OpenCV's general area path."""
    return 1 <= dst_size <= src_size


def area_tab(src_size: int, dst_size: int) -> list[tuple[int, int, np.float32]]:
    """OpenCV's ``computeResizeAreaTab`` for one channel: ``(destination, source, weight)`` rows in its order.

    Destination pixel ``d`` covers source ``[d * scale, (d + 1) * scale)``; each source pixel it
    touches gets the share of it that lies inside, divided by the cell's width. The 1e-3
    thresholds and the float32 rounding of the weights are OpenCV's.
    """
    scale = 1.0 / (dst_size / src_size)  # OpenCV: scale_x = 1. / inv_scale_x
    tab = []
    for d in range(dst_size):
        fs1 = d * scale
        fs2 = fs1 + scale
        cell = min(scale, src_size - fs1)
        s1, s2 = math.ceil(fs1), math.floor(fs2)
        s2 = min(s2, src_size - 1)
        s1 = min(s1, s2)
        if s1 - fs1 > 1e-3:
            tab.append((d, s1 - 1, np.float32((s1 - fs1) / cell)))
        for s in range(s1, s2):
            tab.append((d, s, np.float32(1.0 / cell)))
        if fs2 - s2 > 1e-3:
            tab.append((d, s2, np.float32(min(min(fs2 - s2, 1.0), cell) / cell)))
    return tab


class AreaShrink:
    """One shrink, ``(height, width) -> (size_h, size_w)``: its tables, its scratch, its last frame.

    Horizontal rows become ``(slots, size_w)`` arrays of sources and weights (a destination
    pixel covers at most ``slots`` sources; empty slots weigh 0, which adds an exact 0.0 to a
    non-negative float32 sum); vertical rows become, per destination row, its source rows and
    weights in OpenCV's order (``y_start`` delimits each row's run); ``x_span`` holds the first
    and last destination column each source column feeds. Calling it leaves
    ``max(a, b)`` in ``a`` and writes its shrunk copy into ``out``. It keeps the last pooled
    frame and its shrunk copy (both zero at first, which agree): a destination row none of whose
    source rows changed since the last call is copied from it, not summed again. Consecutive
    Atari frames differ in a few rows, so most of a frame is a copy.
    """

    def __init__(self, src_shape: tuple[int, int], dst_shape: tuple[int, int]):
        (h, w), (dh, dw) = src_shape, dst_shape
        if not (supported(h, dh) and supported(w, dw)) or (h % dh == 0 and w % dw == 0):
            raise ValueError(f"AreaShrink takes OpenCV's general area path (no enlargement, not both scales "
                             f"integers): {src_shape} -> {dst_shape}")
        xtab = area_tab(w, dw)
        slots = max(np.bincount([d for d, _, _ in xtab]))
        self.x_src = np.zeros((slots, dw), dtype=np.int64)
        self.x_w = np.zeros((slots, dw), dtype=np.float32)
        filled = np.zeros(dw, dtype=np.int64)
        for d, s, a in xtab:
            self.x_src[filled[d], d], self.x_w[filled[d], d] = s, a
            filled[d] += 1
        self.x_span = np.array([[min(d for d, s, _ in xtab if s == c) for c in range(w)],
                                [max(d for d, s, _ in xtab if s == c) for c in range(w)]], dtype=np.int64)
        ytab = area_tab(h, dh)  # destination rows in order, each one's sources rising: OpenCV's order
        self.y_start = np.searchsorted([d for d, _, _ in ytab], np.arange(dh + 1)).astype(np.int64)
        self.y_src = np.array([s for _, s, _ in ytab], dtype=np.int64)
        self.y_w = np.array([b for _, _, b in ytab], dtype=np.float32)
        self.src_shape, self.dst_shape = (h, w), (dh, dw)
        self.last = np.zeros((h, w), dtype=np.uint8)
        self.last_out = np.zeros((dh, dw), dtype=np.uint8)
        self._changed = np.zeros(h, dtype=np.bool_)
        self._row = np.zeros(w, dtype=np.float32)
        self._h = np.zeros(dw, dtype=np.float32)
        self._sum = np.zeros(dw, dtype=np.float32)

    def __call__(self, a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
        return area_max(a, b, self.x_src, self.x_w, self.y_start, self.y_src, self.y_w, self.last, self.last_out,
                        self._changed, self._row, self._h, self._sum, out)


@njit(cache=True, nogil=True, boundscheck=False)
def area_max(a, b, x_src, x_w, y_start, y_src, y_w, last, last_out, changed, row, h, acc, out):
    """``out = cv2.resize(np.maximum(a, b, out=a), out.shape[::-1], interpolation=cv2.INTER_AREA)``, bit for bit.

    The max is left in ``a``, as ``AtariPreprocessing`` leaves it in its first screen buffer
    (a step that ends before its last two frames reuses it), and compared row by row with the
    last call's (``last``, then updated). A destination row fed only by unchanged rows is the
    last call's (``last_out``); any other is summed as OpenCV sums it (:func:`shrink_row`).
    Tables and scratch from :class:`AreaShrink`.
    """
    height, width = a.shape
    slots, dw = x_w.shape
    for y in range(height):
        ay, by, ly = a[y], b[y], last[y]
        diff = 0
        for c in range(width):
            v = max(ay[c], by[c])
            ay[c] = v
            diff |= v ^ ly[c]
        changed[y] = diff != 0
        if diff != 0:
            for c in range(width):
                ly[c] = ay[c]
    for dy in range(out.shape[0]):
        redo = False
        for j in range(y_start[dy], y_start[dy + 1]):
            redo |= changed[y_src[j]]
        if not redo:
            for dx in range(dw):
                out[dy, dx] = last_out[dy, dx]
            continue
        shrink_row(last, dy, x_src, x_w, y_start, y_src, y_w, row, h, acc, out[dy])
        for dx in range(dw):
            last_out[dy, dx] = out[dy, dx]
    return out


@njit(cache=True, nogil=True, boundscheck=False)
def shrink_row(src, dy, x_src, x_w, y_start, y_src, y_w, row, h, acc, out_row):
    """Destination row ``dy`` of the ``INTER_AREA`` shrink of ``src`` into ``out_row``, summed as OpenCV sums it:
    the horizontal sums of each of its source rows in order (:func:`horizontal_sums`), added with
    the row's weight (:func:`add_weighted`), then rounded (:func:`round_row`)."""
    j0, j1 = y_start[dy], y_start[dy + 1]
    dw = out_row.shape[0]
    for j in range(j0, j1):
        horizontal_sums(src[y_src[j]], x_src, x_w, row, h, 0, dw)
        add_weighted(acc, y_w[j], h, j == j0, 0, dw)
    round_row(acc, out_row, 0, dw)


@njit(cache=True, nogil=True, boundscheck=False)
def horizontal_sums(line, x_src, x_w, row, h, d0, d1):
    """One source row's horizontal sums ``h[d0:d1]``: the row as float32 (``row``), then a weight slot at a time.

    A destination column's sums depend on its own source columns only (:attr:`AreaShrink.x_span`),
    so a caller may redo the columns fed by the pixels that changed and keep the others.
    """
    slots = x_w.shape[0]
    for c in range(line.shape[0]):
        row[c] = np.float32(line[c])
    for dx in range(d0, d1):
        h[dx] = row[x_src[0, dx]] * x_w[0, dx]
    for k in range(1, slots):
        for dx in range(d0, d1):
            h[dx] += row[x_src[k, dx]] * x_w[k, dx]


@njit(cache=True, nogil=True, boundscheck=False)
def add_weighted(acc, beta, h, first, d0, d1):
    """``acc += beta * h`` in float32 over columns ``d0:d1`` (``acc = beta * h`` for a destination row's first source row)."""
    if first:
        for dx in range(d0, d1):
            acc[dx] = beta * h[dx]
    else:
        for dx in range(d0, d1):
            acc[dx] += beta * h[dx]


@njit(cache=True, nogil=True, boundscheck=False)
def round_row(acc, out_row, d0, d1):
    """Round half to even and saturate to uint8 (columns ``d0:d1``), as ``saturate_cast<uchar>``."""
    for dx in range(d0, d1):
        out_row[dx] = np.uint8(min(max(np.rint(acc[dx]), np.float32(0.0)), np.float32(255.0)))
