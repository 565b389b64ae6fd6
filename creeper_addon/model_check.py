"""Validation of Creeper models: what makes a model impossible to simulate, named by its element
(and by file and line when the model came from text), so that an editor can select it.

Every check works on any object with a Model's fields (model.Model), whatever its source."""

from __future__ import annotations

import math

import numpy as np

MAX_RIGIDITY = 1.0
"""Largest rigidity r of eq. 3 a line may have."""


class ModelError(Exception):
    """A model that cannot be simulated.

    `message` names the problem in the engine's terms (points and lines by index); `points` and
    `lines` list the offending elements so an editor can select them; `where` is a prefix such as
    "biped.txt:12" that `str()` puts in front of the message.
    """

    def __init__(self, message: str, *, where: str = "", points=(), lines=()):
        super().__init__(message)
        self.message = message
        self.where = where
        self.points = tuple(int(p) for p in points)
        self.lines = tuple(int(i) for i in lines)

    def __str__(self) -> str:
        return f"{self.where}: {self.message}" if self.where else self.message


MAX_COORDINATE = 1e4
"""metres: points farther from the origin are refused (the ground spans -20 to 420 m)."""
MIN_MASS, MAX_MASS = 1e-6, 1e6
"""kg: masses beyond these are refused; eq. 3 shares a line's correction by inverse mass, and a
mass of 1e-320 has an infinite one."""


def validate_model(model, end_lineno: int = 0) -> list[str]:
    """Check that the model can be simulated; raise ModelError or return warnings.

    Works for models from any source: when the model came from text, errors carry "FILE:LINE".
    """
    def where_point(p):
        return _where(model, model.point_lineno, p)

    def where_line(k):
        return _where(model, model.line_lineno, k)

    end = f"{model.source}:{end_lineno or 1}" if model.source else ""
    if model.n_points == 0:
        raise ModelError("the model has no points", where=end)
    for p, (xy, mass) in enumerate(zip(model.points, model.mass)):
        if not np.all(np.isfinite(xy)):
            raise ModelError(f"point {p} has a coordinate that is not a finite number",
                             where=where_point(p), points=[p])
        if np.any(np.abs(xy) > MAX_COORDINATE):
            raise ModelError(f"point {p} lies {np.max(np.abs(xy)):g} m from the origin; "
                             f"draw creatures within {MAX_COORDINATE:g} m of it",
                             where=where_point(p), points=[p])
        if not (mass > 0) or math.isnan(mass):
            raise ModelError(f"point {p} has mass {mass:g}; a mass must be positive "
                             "(or 'fixed')", where=where_point(p), points=[p])
        if not (model.fixed[p] or MIN_MASS <= mass <= MAX_MASS):
            raise ModelError(f"point {p} has mass {mass:g}; a mass must be from {MIN_MASS:g} "
                             f"to {MAX_MASS:g} kg (or 'fixed')", where=where_point(p), points=[p])
    if model.n_lines == 0:
        raise ModelError("the model has no lines", where=end)
    seen = {}
    for k, (i, j) in enumerate(model.lines.tolist()):
        for end_index in (i, j):
            if not 0 <= end_index < model.n_points:
                raise ModelError(f"line {k} refers to point {end_index}, but the points are "
                                 f"numbered 0 to {model.n_points - 1}", where=where_line(k),
                                 lines=[k])
        if i == j:
            raise ModelError(f"line {k} goes from point {i} to itself", where=where_line(k),
                             points=[i], lines=[k])
        key = (min(i, j), max(i, j))
        if key in seen:
            raise ModelError(f"line {k} duplicates line {seen[key]} (points {i} and {j})",
                             where=where_line(k), points=[i, j], lines=[seen[key], k])
        seen[key] = k
        r = model.rigidity[k]
        if not (0 < r <= MAX_RIGIDITY):
            raise ModelError(f"line {k} has rigidity {r:g}; rigidity must be in (0, "
                             f"{MAX_RIGIDITY:g}]", where=where_line(k), lines=[k])
    zero = np.flatnonzero(model.rest_length <= 1e-9)
    if len(zero):
        k = int(zero[0])
        i, j = model.lines[k].tolist()
        raise ModelError(f"line {k} between points {i} and {j} has zero length",
                         where=where_line(k), points=[i, j], lines=[k])
    pieces = connected_pieces(model)
    if len(pieces) > 1:
        stray = pieces[1]
        raise ModelError(f"the model is in {len(pieces)} disconnected pieces; points "
                         f"{_list_text(stray)} are not connected to point 0",
                         where=where_point(stray[0]), points=stray)
    if np.all(model.fixed):
        raise ModelError("every point is fixed: nothing can move", where=end,
                         points=range(model.n_points))
    _validate_pairs(model)
    warnings = []
    if model.n_muscles == 0:
        warnings.append(_join(end, "warning: the model has no muscles, so it cannot walk"))
    return warnings


def _validate_pairs(model) -> None:
    """Each pair joins two different muscles, and no muscle is in two pairs."""
    paired = {}
    for n, (k, l) in enumerate(model.pairs.tolist()):
        where = _where(model, model.pair_lineno, n)
        for line in (k, l):
            if not 0 <= line < model.n_lines:
                raise ModelError(f"pair {k} {l} refers to line {line}, but the lines are "
                                 f"numbered 0 to {model.n_lines - 1}", where=where)
            if not model.muscle[line]:
                raise ModelError(f"pair {k} {l}: line {line} is not a muscle; only muscles "
                                 "are pairs of limbs", where=where, lines=[line])
        if k == l:
            raise ModelError(f"pair {k} {l} pairs line {k} with itself", where=where,
                             lines=[k])
        for line in (k, l):
            if line in paired:
                raise ModelError(f"line {line} is in two pairs (with line {paired[line]} and "
                                 f"with line {l if line == k else k}); a muscle has at most "
                                 "one partner", where=where, lines=[line])
        paired[k], paired[l] = l, k


def pairs_from_ids(pair_id) -> np.ndarray:
    """Pairs (K, 2) of line indices from a pair id per line (0: none), as an editor stores them:
    each id other than 0 must be on exactly two lines, else ModelError naming them."""
    pair_id = np.asarray(pair_id, dtype=np.int64).reshape(-1)
    pairs = []
    for value in np.unique(pair_id[pair_id != 0]).tolist():
        lines = np.flatnonzero(pair_id == value).tolist()
        if len(lines) != 2:
            raise ModelError(f"pair {value} is on {len(lines)} line{'s' * (len(lines) > 1)} "
                             f"({_list_text(lines)}); a pair joins exactly two muscles",
                             lines=lines)
        pairs.append(lines)
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def connected_pieces(model) -> list[list[int]]:
    """Points grouped by connectivity through lines, the piece holding point 0 first."""
    parent = list(range(model.n_points))

    def root(p):
        while parent[p] != p:
            parent[p] = parent[parent[p]]
            p = parent[p]
        return p

    for i, j in model.lines.tolist():
        parent[root(i)] = root(j)
    pieces = {}
    for p in range(model.n_points):
        pieces.setdefault(root(p), []).append(p)
    return sorted(pieces.values(), key=lambda piece: piece[0])


def _where(model, linenos, index):
    if model.source and index < len(linenos):
        return f"{model.source}:{linenos[index]}"
    return ""


def _join(where, message):
    return f"{where}: {message}" if where else message


def _list_text(indices, limit=8):
    shown = ", ".join(str(i) for i in indices[:limit])
    return shown + (f" and {len(indices) - limit} more" if len(indices) > limit else "")
