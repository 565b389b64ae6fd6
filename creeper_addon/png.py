"""The fitness graph of paper Figure 7 (one dot per individual per generation, best and mean as
lines) as pixels, and a PNG writer, with numpy and zlib only: Blender's Python has no matplotlib.

`render_fitness_graph` returns an (H, W, 4) uint8 RGBA array whose row 0 is the top; Blender's
`Image.pixels` runs from the bottom row, as floats: `np.flipud(rgba).ravel() / 255`.
"""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np

BACKGROUND = (255, 255, 255, 255)
AXIS = (40, 40, 40, 255)
GRID = (225, 225, 225, 255)
DOT = (120, 150, 190, 255)
BEST = (200, 30, 30, 255)
MEAN = (20, 60, 160, 255)

# A 3x5 pixel font: the characters tick labels and the legend need.
_GLYPHS = {
    "0": "111101101101111", "1": "010110010010111", "2": "111001111100111",
    "3": "111001111001111", "4": "101101111001001", "5": "111100111001111",
    "6": "111100111101111", "7": "111001001010010", "8": "111101111101111",
    "9": "111101111001111", "-": "000000111000000", ".": "000000000000010",
    " ": "000000000000000", "a": "000011101101011", "b": "100100111101111",
    "e": "000111111100111", "f": "011100110100100", "g": "000011101011110",
    "i": "010000010010010", "m": "000111111101101", "n": "000110101101101",
    "o": "000111101101111", "r": "000111100100100", "s": "000011110001110",
    "t": "010111010010011",
}
PNG_COMPRESSION = 3
"""zlib's level: a fitness graph of 150 generations compresses in 3.6 ms to 39 kB at 3, in 13 ms
to 27 kB at 6 (zlib's default), and a run rewrites it a hundred times."""
_SCALE = 2
_CHAR_W = 4 * _SCALE


def encode_png(rgba: np.ndarray) -> bytes:
    """An (H, W, 4) uint8 array (row 0 at the top) as PNG file bytes (8-bit RGBA)."""
    rgba = np.ascontiguousarray(rgba, dtype=np.uint8)
    h, w, c = rgba.shape
    if c != 4:
        raise ValueError("expected an RGBA image")
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rgba.reshape(h, w * 4)], axis=1)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw.tobytes(), PNG_COMPRESSION))
            + chunk(b"IEND", b""))


def nice_ticks(lo: float, hi: float, max_ticks: int = 7) -> np.ndarray:
    """Round tick values (1, 2 or 5 × 10^k apart) covering [lo, hi]."""
    span = max(hi - lo, 1e-12)
    raw = span / max(max_ticks - 1, 1)
    magnitude = 10.0 ** math.floor(math.log10(raw))
    step = next(m * magnitude for m in (1, 2, 5, 10) if m * magnitude >= raw)
    return np.arange(math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9) + 1) * step


def _label(value: float, step: float) -> str:
    decimals = max(0, -int(math.floor(math.log10(step) + 1e-9))) if step > 0 else 0
    text = f"{value:.{decimals}f}"
    return "0" if text.strip("-0.") == "" else text


class _Canvas:
    def __init__(self, width, height):
        self.img = np.empty((height, width, 4), np.uint8)
        self.img[:] = BACKGROUND
        self.h, self.w = height, width

    def points(self, xs, ys, color, size=1):
        """Square dots of `size` pixels at (x, y) pixel positions, clipped to the canvas."""
        xs = np.rint(np.asarray(xs, float)).astype(np.int64)
        ys = np.rint(np.asarray(ys, float)).astype(np.int64)
        offsets = np.arange(size) - (size - 1) // 2
        xx = (xs[:, None, None] + offsets[None, :, None]).ravel()
        yy = (ys[:, None, None] + offsets[None, None, :]).ravel()
        ok = (xx >= 0) & (xx < self.w) & (yy >= 0) & (yy < self.h)
        self.img[yy[ok], xx[ok]] = color

    def polyline(self, xs, ys, color, size=1):
        xs, ys = np.asarray(xs, float), np.asarray(ys, float)
        if len(xs) == 1:
            self.points(xs, ys, color, size)
            return
        n = np.maximum(np.ceil(np.maximum(np.abs(np.diff(xs)), np.abs(np.diff(ys)))), 1)
        n = n.astype(np.int64)
        segment = np.repeat(np.arange(len(n)), n)
        t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
        px = xs[segment] + t * (xs[segment + 1] - xs[segment])
        py = ys[segment] + t * (ys[segment + 1] - ys[segment])
        self.points(np.append(px, xs[-1]), np.append(py, ys[-1]), color, size)

    def text(self, x, y, text, color, align="left"):
        """Text with its top edge at y; align "left", "right" or "center" on x."""
        width = len(text) * _CHAR_W - _SCALE
        x0 = {"left": x, "right": x - width, "center": x - width // 2}[align]
        for k, ch in enumerate(text):
            glyph = np.array([c == "1" for c in _GLYPHS.get(ch, _GLYPHS[" "])]).reshape(5, 3)
            gy, gx = np.nonzero(np.kron(glyph, np.ones((_SCALE, _SCALE), bool)))
            self.points(x0 + k * _CHAR_W + gx, y + gy, color)


def render_fitness_graph(history, width: int = 640, height: int = 400) -> np.ndarray:
    """Paper Figure 7: fitness (y) of every individual (dots) per generation (x), with the best
    and the mean of each generation as lines. `history` is a list of per-generation arrays."""
    history = [np.asarray(h, dtype=np.float64).ravel() for h in history]
    history = [h[np.isfinite(h)] for h in history]
    canvas = _Canvas(width, height)
    left, right, top, bottom = 56, width - 12, 22, height - 34
    n_gen = len(history)
    values = np.concatenate(history) if n_gen else np.zeros(0)
    # The y range spans the best line and all but the lowest 1% of the dots: one catastrophic
    # individual must not squash the graph (its dot is left out, the best line never is).
    best = np.array([h.max() if len(h) else np.nan for h in history])
    mean = np.array([h.mean() if len(h) else np.nan for h in history])
    lo = min(float(np.percentile(values, 1)), 0.0) if len(values) else -1.0
    hi = max(float(np.nanmax(best)), 0.0) if len(values) else 1.0
    if hi - lo < 1e-9:
        lo, hi = lo - 1.0, hi + 1.0
    pad = 0.05 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    # Generations are numbered from 1, as the console numbers them; the axis spans 1..n.
    g_hi = max(n_gen, 2)

    def px(g):
        return left + (np.asarray(g, float) - 1) / (g_hi - 1) * (right - left)

    def py(f):
        return bottom - (np.asarray(f, float) - lo) / (hi - lo) * (bottom - top)

    y_ticks = nice_ticks(lo, hi, max_ticks=9)
    y_step = float(y_ticks[1] - y_ticks[0]) if len(y_ticks) > 1 else 1.0
    for value in y_ticks:
        y = float(py(value))
        canvas.polyline([left, right], [y, y], AXIS if abs(value) < 1e-12 else GRID)
        canvas.text(left - 6, int(y) - 5, _label(value, y_step), AXIS, align="right")
    x_ticks = nice_ticks(1, g_hi, max_ticks=9)
    x_ticks = x_ticks[(x_ticks == np.round(x_ticks)) & (x_ticks >= 1)]
    for g in x_ticks:
        x = float(px(g))
        canvas.polyline([x, x], [bottom, bottom + 4], AXIS)
        canvas.text(int(x), bottom + 8, f"{int(g)}", AXIS, align="center")
    canvas.polyline([left, left, right], [top, bottom, bottom], AXIS)
    canvas.text((left + right) // 2, height - 12, "generation", AXIS, align="center")

    if n_gen:
        gens = np.concatenate([np.full(len(h), k) for k, h in enumerate(history, start=1)])
        every = np.concatenate(history)
        shown = every >= lo
        canvas.points(px(gens[shown]), py(every[shown]), DOT, size=2)
        drawn = np.isfinite(best)
        g = np.arange(1, n_gen + 1)[drawn]
        canvas.polyline(px(g), py(np.clip(mean[drawn], lo, hi)), MEAN, size=2)
        canvas.polyline(px(g), py(best[drawn]), BEST, size=2)
    canvas.text(left + 8, top + 4, "best", BEST)
    canvas.text(left + 8 + 6 * _CHAR_W, top + 4, "mean", MEAN)
    canvas.text(4, 4, "fitness", AXIS)
    return canvas.img
