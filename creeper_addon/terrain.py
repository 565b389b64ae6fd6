"""Ground for the creatures: a polyline with increasing x (docs/formats.md, A terrain file),
flat, loaded, or random.

Random terrain is smooth value noise drawn from a few named parameters and a seed (paper §5.2: "the
shape of the terrain is parameterized and is randomly generated for each individual").
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

import numpy as np

from .params import Params, finite_number

from .fileio import JsonFileError, read_json

TERRAIN_START = -20.0
"""metres: the ground begins this far behind the origin (creatures may walk backwards)."""
TERRAIN_END = 420.0
"""metres: beyond any walker's reach in 30 s (14 m/s is far past a sprinting human)."""
TERRAIN_SPACING = 0.25
"""metres between the points of a generated terrain."""
LEVEL_UNTIL = 2.0
"""metres: random terrain is level up to here, so every trial starts on flat ground in the drawn
pose (draw creatures around the origin), then blends in over BLEND metres."""
BLEND = 2.0
ON_GROUND = 1e-6
"""metres: a point drawn this close below the ground is on it (float32 and interpolation)."""
MAX_COORDINATE = 1e6
"""metres: terrain points farther from the origin are refused: a ground that long would need
collision cells metres wide, and rounding at such x moves a creature by millimetres."""
MAX_BUMP_HEIGHT = 100.0
MAX_BUMP_LENGTH = 1e4
MAX_SLOPE = 45.0
"""degrees: a slope must be steeper than -MAX_SLOPE and less steep than MAX_SLOPE."""


class TerrainError(ValueError):
    """A terrain that cannot be used; str() names the file and the problem."""


@dataclass(frozen=True)
class TerrainParams(Params):
    """The parameters random terrain is drawn from."""

    bump_height: float = 0.05
    """metres: typical height of the bumps: the spread of the big-scale noise's knots (the cosine
    easing between knots makes the ground's own standard deviation about 0.86 of it)."""
    bump_length: float = 1.0
    """metres: typical distance between bumps (the big-scale noise's knot spacing)."""
    roughness: float = 0.3
    """0–1: share of small-scale detail (knots a quarter of bump_length apart) in the height."""
    slope: float = 0.0
    """degrees: overall incline, uphill positive."""

    def check(self) -> None:
        if not (0 <= self.bump_height <= MAX_BUMP_HEIGHT):
            raise TerrainError(f"bump height {self.bump_height} must be from 0 to "
                               f"{MAX_BUMP_HEIGHT:g} m")
        if not (0.1 <= self.bump_length <= MAX_BUMP_LENGTH):
            raise TerrainError(f"bump length {self.bump_length} must be from 0.1 to "
                               f"{MAX_BUMP_LENGTH:g} m")
        if not (0 <= self.roughness <= 1):
            raise TerrainError(f"roughness {self.roughness} must be between 0 and 1")
        if not (-MAX_SLOPE < self.slope < MAX_SLOPE):
            raise TerrainError(f"slope {self.slope} must be between -{MAX_SLOPE:g} and "
                               f"{MAX_SLOPE:g} degrees")


class Terrain:
    """A polyline ground: `points` (K, 2) metres with strictly increasing x."""

    def __init__(self, points, source: str = "terrain"):
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise TerrainError(f"{source}: a terrain needs at least two [x, y] points")
        if not np.all(np.isfinite(pts)):
            k = int(np.flatnonzero(~np.all(np.isfinite(pts), axis=1))[0])
            raise TerrainError(f"{source}: point {k} is not a pair of finite numbers")
        far = np.flatnonzero(np.abs(pts).max(axis=1) > MAX_COORDINATE)
        if len(far):
            k = int(far[0])
            raise TerrainError(f"{source}: point {k} ({pts[k, 0]:g}, {pts[k, 1]:g}) lies more "
                               f"than {MAX_COORDINATE:g} m from the origin")
        bad = np.flatnonzero(np.diff(pts[:, 0]) <= 0)
        if len(bad):
            k = int(bad[0]) + 1
            raise TerrainError(f"{source}: x must increase, but point {k} (x = {pts[k, 0]:g}) "
                               f"does not lie right of point {k - 1} (x = {pts[k - 1, 0]:g})")
        self.points = pts
        self.source = source

    @classmethod
    def generated(cls, points: np.ndarray, source: str) -> "Terrain":
        """A terrain of (K, 2) points valid by construction (random_terrain's), taken as they
        are: checking them would cost as much as making them."""
        terrain = cls.__new__(cls)
        terrain.points, terrain.source = points, source
        return terrain

    @property
    def x(self) -> np.ndarray:
        return self.points[:, 0]

    @property
    def y(self) -> np.ndarray:
        return self.points[:, 1]

    def height_at(self, x):
        """Ground height under x (metres); the end segments continue level beyond the ends."""
        return np.interp(x, self.x, self.y)

    def to_json(self) -> dict:
        return {"points": self.points.tolist()}


def check_under(terrain: Terrain, model,
                remedy: str = "draw it over the ground or make the ground longer") -> None:
    """Refuse a ground that does not reach under every movable point of `model` as drawn:
    beyond its ends there is nothing to stand on. A creature with fixed points starts where it
    is drawn (see physics.initial_state), so none of its movable points may be drawn below it."""
    x = model.points[~model.fixed, 0]
    lo, hi = float(np.min(x)), float(np.max(x))
    if lo < terrain.x[0] or hi > terrain.x[-1]:
        raise TerrainError(f"{terrain.source} covers x = {terrain.x[0]:g} to {terrain.x[-1]:g} m, "
                           f"but the creature's points span x = {lo:g} to {hi:g} m: {remedy}")
    if model.fixed.any():
        ground = terrain.height_at(model.points[:, 0])
        # On the ground within rounding (a vertex snapped onto a sloped face, say) is on it:
        # initial_state puts it there.
        below = np.flatnonzero(~model.fixed & (model.points[:, 1] < ground - ON_GROUND))
        if below.size:
            k = int(below[0])
            raise TerrainError(f"point {k} is drawn below {terrain.source} (y = "
                               f"{model.points[k, 1]:g} m, the ground {ground[k]:g} m), and the "
                               "creature's fixed points keep it where it is drawn: draw it above "
                               "the ground")


def flat_terrain(model=None) -> Terrain:
    """The line y = 0, as a polyline long enough for any walk: from TERRAIN_START to
    TERRAIN_END, or as far around a creature `model` drawn beyond them."""
    start, end = TERRAIN_START, TERRAIN_END
    if model is not None:
        lo, hi = float(model.points[:, 0].min()), float(model.points[:, 0].max())
        if lo < TERRAIN_START or hi > TERRAIN_END:
            start, end = min(start, lo + TERRAIN_START), max(end, hi + TERRAIN_END)
    return Terrain([[start, 0.0], [end, 0.0]], source="flat")


def random_terrain(params: TerrainParams, seed: int) -> Terrain:
    """Terrain drawn from `params`; the same seed always gives the same ground."""
    params.check()
    rng = np.random.default_rng(np.random.SeedSequence([0x7e4a, int(seed) & 0xFFFFFFFFFFFFFFFF]))
    big = _value_noise(params.bump_length, rng)
    small = _value_noise(params.bump_length / 4, rng)
    r = params.roughness
    height = params.bump_height * (math.sqrt(1 - r * r) * big + r * small)
    height *= _LEVEL_BLEND
    height += math.tan(math.radians(params.slope)) * _PAST_LEVEL
    return Terrain.generated(np.column_stack([_GRID, height]),
                             source=f"random terrain (seed {seed})")


_GRID = np.arange(TERRAIN_START, TERRAIN_END + TERRAIN_SPACING / 2, TERRAIN_SPACING)
"""The x of every random terrain's points."""
_ramp = np.clip((_GRID - LEVEL_UNTIL) / BLEND, 0.0, 1.0)
_LEVEL_BLEND = _ramp * _ramp * (3 - 2 * _ramp)
"""The share of the noise at each x of _GRID: none before LEVEL_UNTIL, all after the BLEND."""
_PAST_LEVEL = np.maximum(_GRID - LEVEL_UNTIL, 0.0)
"""metres past LEVEL_UNTIL, the run of the slope, at each x of _GRID."""
del _ramp
for _fixed in (_GRID, _LEVEL_BLEND, _PAST_LEVEL):
    _fixed.flags.writeable = False


def _value_noise(knot_spacing: float, rng) -> np.ndarray:
    """Unit-variance random heights at knots `knot_spacing` apart, joined by cosine easing,
    at each x of _GRID."""
    n_knots, k, next_k, w, keep = _easing(knot_spacing)
    knots = rng.standard_normal(n_knots)
    return knots[k] * keep + knots[next_k] * w


@functools.lru_cache(maxsize=16)
def _easing(knot_spacing: float) -> tuple:
    """(knots, k, k + 1, w, 1 - w) of _value_noise: at each x of _GRID, the knot k before it
    and the cosine easing weight w of the one after. They depend on x alone, so every terrain
    of a run shares them."""
    s = (_GRID - _GRID[0]) / knot_spacing
    k = np.floor(s).astype(np.int64)
    f = s - k
    w = 0.5 - 0.5 * np.cos(np.pi * f)
    parts = (k, k + 1, w, 1 - w)
    for part in parts:
        part.flags.writeable = False
    return (int(math.ceil((_GRID[-1] - _GRID[0]) / knot_spacing)) + 2, *parts)


def load_terrain(path) -> Terrain:
    """A terrain JSON file {"points": [[x, y], ...]} with increasing x."""
    path = str(path)
    try:
        data = read_json(path, "terrain")
    except JsonFileError as e:
        raise TerrainError(str(e)) from None
    points = data.get("points")
    if not isinstance(points, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(v, (int, float))
                                                        and not isinstance(v, bool) for v in p)
            for p in points):
        raise TerrainError(f'{path}: expected {{"points": [[x, y], ...]}} with numbers')
    huge = next((k for k, p in enumerate(points) if not all(map(finite_number, p))), None)
    if huge is not None:
        raise TerrainError(f"{path}: point {huge} is not a pair of finite numbers")
    return Terrain(points, source=path)


TERRAIN_KINDS = ("flat (level under the creature), rough (random, from the seed) or a FILE of "
                 "terrain points")
"""What the command line's --terrain may be."""


def terrain_from_spec(spec: str, seed: int, params: TerrainParams = TerrainParams(),
                      model=None) -> Terrain:
    """The command line's --terrain: "flat" (under `model` wherever it is drawn), "rough"
    (random from params and seed) or a FILE."""
    if spec == "flat":
        return flat_terrain(model)
    if spec == "rough":
        return random_terrain(params, seed)
    if not os.path.exists(spec):
        raise TerrainError(f"{spec}: cannot read terrain: there is no such file (a terrain is "
                           f"{TERRAIN_KINDS})")
    return load_terrain(spec)


class TerrainBatch:
    """One terrain per individual, packed for constant-time lookups inside a batched step.

    Every terrain is split into cells `cell` metres wide on a shared grid; per cell we keep the
    first segment that reaches into it and the highest ground in it (the bounding box of §3.1's
    test). All lookups are gathers on flat arrays.
    """

    def __init__(self, terrains: list[Terrain]):
        self.n = len(terrains)
        n_pts = max(len(t.points) for t in terrains)
        self.x0 = min(float(t.x[0]) for t in terrains)
        x1 = max(float(t.x[-1]) for t in terrains)
        # Random terrains share one x grid, so what depends on x alone is found once per grid.
        grids, grid_of = [], []
        for t in terrains:
            if not grids or not np.array_equal(t.x, grids[-1]):
                grids.append(t.x)
            grid_of.append(len(grids) - 1)
        min_dx = min(float(np.min(np.diff(x))) for x in grids)
        self.cell = max(min(TERRAIN_SPACING, min_dx), (x1 - self.x0) / 2_000_000)
        self.n_cells = int(math.ceil((x1 - self.x0) / self.cell)) + 1
        self.inv_cell = 1.0 / self.cell
        cell_edges = self.x0 + self.cell * np.arange(self.n_cells + 1)
        per_cell, grid_lookups = 1, []
        for x in grids:
            seg = np.searchsorted(x, cell_edges, side="right") - 1
            inside = np.searchsorted(cell_edges, x, side="right") - 1
            ok = (inside >= 0) & (inside < self.n_cells)
            grid_lookups.append((np.clip(seg[:-1], 0, len(x) - 2), ok, inside[ok]))
            per_cell = max(per_cell, int(np.max(np.diff(np.maximum(seg, 0)))) + 1)
        lookups = [grid_lookups[g] for g in grid_of]
        # Pad every polyline with level points far beyond its end, enough that the segments a
        # step scans from a cell (scan) never leave their own row.
        stride = n_pts + per_cell + 1
        xs = np.empty((self.n, stride))
        ys = np.empty((self.n, stride))
        first = np.empty((self.n, self.n_cells), dtype=np.intp)
        top = np.empty((self.n, self.n_cells))
        for n, (t, (first_in_row, ok, inside)) in enumerate(zip(terrains, lookups)):
            k = len(t.points)
            xs[n, :k] = t.x
            ys[n, :k] = t.y
            xs[n, k:] = t.x[-1] + (x1 - self.x0 + 1.0) * np.arange(1, stride - k + 1)
            ys[n, k:] = t.y[-1]
            first[n] = first_in_row + n * stride
            # Highest ground over each cell: the segment ends inside it and its two edges.
            edge_h = np.interp(cell_edges, t.x, t.y)
            top_cell = np.maximum(edge_h[:-1], edge_h[1:])
            np.maximum.at(top_cell, inside, t.y[ok])
            top[n] = top_cell
        self.xs = xs.ravel()
        self.ys = ys.ravel()
        self.first_segment = first.ravel()
        self.segments_per_cell = per_cell
        # Per flat segment (the one from point k to k + 1), gathered by a step in one take:
        # rows start A (x, y, 0, 0), direction E = B - A (x, y, 0, 0) and the unit normal
        # pointing up out of the ground (x, y). The zero rows make a hit's position and
        # velocity, A + E u and 0, one product of four rows.
        table = np.zeros((10, len(self.xs)))
        table[0], table[1] = self.xs, self.ys
        ex, ey = table[4], table[5]
        np.subtract(self.xs[1:], self.xs[:-1], out=ex[:-1])
        np.subtract(self.ys[1:], self.ys[:-1], out=ey[:-1])
        norm = np.maximum(np.sqrt(ex * ex + ey * ey), 1e-300)
        np.divide(ey, norm, out=table[8])
        np.negative(table[8], out=table[8])
        np.divide(ex, norm, out=table[9])
        self.segments = table
        self.scan = np.arange(per_cell + 1)
        """Segments tested from a cell's first one: they cover the cell and at least `reach`
        beyond it."""
        self._scan_tiled = self._scan_starts = np.empty(0, dtype=np.intp)
        self.reach = min(self.cell, min_dx)
        """metres: a motion shorter than this along x stays within the scanned segments and
        within the cells next to its start cell."""
        # Highest ground within one cell of each cell: bounds the ground under any motion that
        # starts in the cell and moves less than a cell.
        near = top.copy()
        near[:, 1:] = np.maximum(near[:, 1:], top[:, :-1])
        near[:, :-1] = np.maximum(near[:, :-1], top[:, 1:])
        self.cell_top_near = near.ravel()
        self.base_cell = (np.arange(self.n) * self.n_cells)[:, None]
        self._point_cells = {}

    def scan_of_points(self, n_points: int):
        """For n_points points whose scanned segments lie side by side: `scan` once per point
        (n_points·S,) and where each point's copy starts (n_points,). Views of arrays kept for
        the next step, grown when a step has more candidates than any before it."""
        if n_points > len(self._scan_starts):
            capacity = max(n_points, 2 * len(self._scan_starts))
            self._scan_tiled = np.tile(self.scan, capacity)
            self._scan_starts = np.arange(0, self._scan_tiled.size, len(self.scan))
        return self._scan_tiled[:n_points * len(self.scan)], self._scan_starts[:n_points]

    def flat_cell(self, x):
        """Flat cell index of each x (N, P), row n on individual n's ground (clamped to it)."""
        return self.flat_cell_of_points(x.reshape(-1), x.shape[1]).reshape(x.shape)

    def flat_cell_of_points(self, x, p: int):
        """flat_cell of the flat x (N·P,) of N individuals of P points, as a flat array."""
        cells = self._point_cells.get(p)
        if cells is None:
            # cell + base = x / cell + offset, clamped to the row: per point, so that every
            # operation runs over one flat array (broadcasting a row over short rows is slow).
            first = np.repeat(self.base_cell.ravel(), p).astype(np.float64)
            cells = self._point_cells[p] = (first - self.x0 * self.inv_cell, first,
                                            first + (self.n_cells - 1), np.array(self.inv_cell))
        offset, first, last, inv_cell = cells
        s = x * inv_cell + offset
        # fmax and fmin put a NaN x (an individual that blew up) in its row's first cell, where
        # its motion's test fails quietly: the rest of the batch goes on.
        np.fmax(s, first, out=s)
        return np.fmin(s, last, out=s).astype(np.intp)

    def cell_of(self, x):
        """Cell index of each x (clamped to the grid), not yet offset by the individual."""
        s = (x - self.x0) * self.inv_cell
        return np.minimum(np.maximum(s, 0.0), self.n_cells - 1).astype(np.intp)

    def segment_of(self, x, flat_cell):
        """Flat index of the segment under each x, given its flat cell index."""
        seg = self.first_segment[flat_cell]
        for _ in range(self.segments_per_cell - 1):
            seg += self.xs[seg + 1] < x
        return seg

    def segment_under(self, x, individual):
        """Flat index of the segment under each x (flat) on the ground of the individual of the
        same index in `individual`."""
        return self.segment_of(x, self.cell_of(x) + individual * self.n_cells)

    def height_at(self, x):
        """Ground height (N, P) under positions x (N, P)."""
        return self.height_on(self.segment_of(x, self.flat_cell(x)), x)

    def height_on(self, seg, x):
        """Height at x of the line through flat segment `seg`."""
        ax, ay = self.xs[seg], self.ys[seg]
        bx, by = self.xs[seg + 1], self.ys[seg + 1]
        return ay + (by - ay) * (x - ax) / (bx - ax)
