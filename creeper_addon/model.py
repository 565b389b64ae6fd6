"""Creeper models: points and lines, and the model text format (docs/formats.md, The model text
format); model_check.py validates them.

A model is plain data. Points are indexed from 0 in the order they are given; a fixed point has an
infinite mass. Lines whose length a controller drives are muscles; two muscles may be a pair of
limbs, which a symmetric controller drives alike, half a stride apart (paper §7, controller.py).
"""

from __future__ import annotations

import codecs
import math
import re
from dataclasses import dataclass, field

import numpy as np

from .fileio import write_text_atomic
from .model_check import ModelError, validate_model

DEFAULT_MASS = 1.0
DEFAULT_RIGIDITY = 0.5
"""Rigidity r of eq. 3 when a line gives none; eq. 3 is stable for one line up to r < 4 and for a
point shared by k lines roughly up to r < 4/k, so 0.5 suits joints of up to about six lines."""


@dataclass
class Model:
    """A creature: `points` (P, 2) metres with x forward and y up, `mass` (P,) kg (inf = fixed),
    `lines` (L, 2) point indices, `rigidity` (L,) the r of eq. 3, `muscle` (L,) bool, `pairs`
    (K, 2) line indices of the muscles that are pairs of limbs (each pair's lower index first,
    pairs in the order of it)."""

    name: str
    points: np.ndarray
    lines: np.ndarray
    mass: np.ndarray = None
    rigidity: np.ndarray = None
    muscle: np.ndarray = None
    pairs: np.ndarray = None
    point_lineno: tuple = field(default=(), compare=False, repr=False)
    line_lineno: tuple = field(default=(), compare=False, repr=False)
    pair_lineno: tuple = field(default=(), compare=False, repr=False)
    source: str = field(default="", compare=False, repr=False)

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 2)
        self.lines = np.asarray(self.lines, dtype=np.int64).reshape(-1, 2)
        n_points, n_lines = len(self.points), len(self.lines)
        self.mass = _column(self.mass, n_points, DEFAULT_MASS, np.float64)
        self.rigidity = _column(self.rigidity, n_lines, DEFAULT_RIGIDITY, np.float64)
        self.muscle = _column(self.muscle, n_lines, False, bool)
        pairs = np.asarray(() if self.pairs is None else self.pairs, dtype=np.int64).reshape(-1, 2)
        order = np.argsort(pairs.min(axis=1), kind="stable")
        self.pairs = np.sort(pairs, axis=1)[order]
        self.pair_lineno = tuple(self.pair_lineno[k] for k in order) if self.pair_lineno else ()

    def __eq__(self, other):
        if not isinstance(other, Model):
            return NotImplemented
        return self.name == other.name and all(
            a.shape == b.shape and np.array_equal(a, b)
            for a, b in zip(self._arrays(), other._arrays())
        )

    def _arrays(self):
        return self.points, self.lines, self.mass, self.rigidity, self.muscle, self.pairs

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def n_lines(self) -> int:
        return len(self.lines)

    @property
    def n_muscles(self) -> int:
        return int(self.muscle.sum())

    @property
    def muscle_pairs(self) -> list[tuple[int, int]]:
        """The pairs as muscle numbers (0 = the first muscle in line order), as the network's
        inputs and outputs number them."""
        number = np.cumsum(self.muscle) - 1
        return [(int(number[a]), int(number[b])) for a, b in self.pairs.tolist()]

    @property
    def fixed(self) -> np.ndarray:
        return np.isinf(self.mass)

    @property
    def rest_length(self) -> np.ndarray:
        """Drawn length of every line, metres."""
        d = self.points[self.lines[:, 1]] - self.points[self.lines[:, 0]]
        return np.hypot(d[:, 0], d[:, 1])

    @property
    def body_length(self) -> float:
        """The larger extent of the drawn model, along x or y, metres: the unit of "body lengths"
        (a biped's height, a quadruped's length)."""
        return float(np.ptp(self.points, axis=0).max()) if self.n_points else 0.0

    def summary(self) -> str:
        fixed = int(self.fixed.sum())
        text = (f"{self.name}: {self.n_points} points, {self.n_lines} lines, "
                f"{self.n_muscles} muscles")
        text += f", {len(self.pairs)} pairs" if len(self.pairs) else ""
        return text + (f", {fixed} fixed" if fixed else "")

    def fingerprint(self) -> dict:
        """What a genome must match to drive this model: its network's shape depends on these."""
        return {"points": self.n_points, "lines": self.n_lines, "muscles": self.n_muscles}


def _column(values, n, default, dtype):
    if values is None:
        return np.full(n, default, dtype=dtype)
    return np.asarray(values, dtype=dtype).reshape(n)


# --- the text format -------------------------------------------------------------------------

_ARITY = {"name": (1, None), "point": (2, 3), "line": (2, 3), "muscle": (2, 3), "pair": (2, 2)}
_USAGE = {"name": "name <text>", "point": "point <x> <y> [mass | fixed]",
          "line": "line <i> <j> [rigidity]", "muscle": "muscle <i> <j> [rigidity]",
          "pair": "pair <k> <l>"}
_LINE_END = re.compile(r"\r\n|\r|\n")
r"""Lines end at \n, \r\n or \r only: str.splitlines also breaks at \f, \v and Unicode's
separators, which miscounted lines and cut comments."""


def parse_model(text: str, filename: str = "<model>") -> tuple[Model, list[str]]:
    """Read the model text format; return the validated model and its warnings.

    Raises ModelError whose `str()` is "FILE:LINE: message".
    """
    name = None
    points, masses, point_lineno = [], [], []
    lines, rigidity, muscle, line_lineno = [], [], [], []
    pairs, pair_lineno = [], []
    last_lineno = 0
    rows = _LINE_END.split(text)
    if rows[-1] == "":
        rows.pop()      # after the last line's end
    for lineno, raw in enumerate(rows, start=1):
        last_lineno = lineno
        words = raw.split("#", 1)[0].split()
        if not words:
            continue
        where = f"{filename}:{lineno}"
        keyword, args = words[0], words[1:]
        if keyword not in _ARITY:
            raise ModelError(f"unknown keyword {keyword!r} (expected name, point, line, muscle "
                             "or pair)", where=where)
        low, high = _ARITY[keyword]
        if len(args) < low or (high is not None and len(args) > high):
            raise ModelError(f"{keyword} takes {_arity_text(low, high)}, got {len(args)}: "
                             f"expected {_USAGE[keyword]!r}", where=where)
        if keyword == "name":
            name = " ".join(args)
        elif keyword == "point":
            x, y = _number(args[0], "x", where), _number(args[1], "y", where)
            mass = DEFAULT_MASS
            if len(args) == 3:
                mass = math.inf if args[2] == "fixed" else _number(args[2], "mass", where)
            points.append((x, y))
            masses.append(mass)
            point_lineno.append(lineno)
        elif keyword == "pair":
            pairs.append((_index(args[0], where, "line"), _index(args[1], where, "line")))
            pair_lineno.append(lineno)
        else:
            i, j = _index(args[0], where), _index(args[1], where)
            lines.append((i, j))
            rigidity.append(_number(args[2], "rigidity", where) if len(args) == 3
                            else DEFAULT_RIGIDITY)
            muscle.append(keyword == "muscle")
            line_lineno.append(lineno)
    model = Model(name=name or _stem(filename), points=np.array(points).reshape(-1, 2),
                  lines=np.array(lines, dtype=np.int64).reshape(-1, 2), mass=masses,
                  rigidity=rigidity, muscle=muscle, pairs=pairs, point_lineno=tuple(point_lineno),
                  line_lineno=tuple(line_lineno), pair_lineno=tuple(pair_lineno), source=filename)
    warnings = validate_model(model, end_lineno=last_lineno)
    return model, warnings


def read_model(path) -> tuple[Model, list[str]]:
    """Read and validate a model file; unreadable files raise ModelError too."""
    path = str(path)
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise ModelError(f"cannot read model: {e.strerror or e}", where=path) from None
    # Read the same with or without the byte-order mark Notepad writes; the rest is decoded
    # alone, so that an error's offset counts in it.
    body = data.removeprefix(codecs.BOM_UTF8)
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as e:
        line = len(_LINE_END.split(body[:e.start].decode("utf-8")))  # valid up to there
        raise ModelError(f"not UTF-8 text (byte 0x{body[e.start]:02x}): save the model as UTF-8",
                         where=f"{path}:{line}") from None
    return parse_model(text, path)


def format_model(model: Model) -> str:
    """The model as text; `parse_model(format_model(m))` equals `m` exactly (floats use repr)."""
    out = [f"name {model.name}"]
    for (x, y), mass in zip(model.points.tolist(), model.mass.tolist()):
        extra = "" if mass == DEFAULT_MASS else (" fixed" if math.isinf(mass) else f" {mass!r}")
        out.append(f"point {x!r} {y!r}{extra}")
    for (i, j), r, is_muscle in zip(model.lines.tolist(), model.rigidity.tolist(),
                                    model.muscle.tolist()):
        extra = "" if r == DEFAULT_RIGIDITY else f" {r!r}"
        out.append(f"{'muscle' if is_muscle else 'line'} {i} {j}{extra}")
    out += [f"pair {k} {l}" for k, l in model.pairs.tolist()]
    return "\n".join(out) + "\n"


def write_model(model: Model, path) -> None:
    write_text_atomic(path, format_model(model))


def _arity_text(low, high):
    if high is None:
        return f"at least {low} value" + ("s" if low > 1 else "")
    if low == high:
        return f"{low} values"
    return f"{low} to {high} values"


def _number(word: str, what: str, where: str) -> float:
    try:
        value = float(word)
    except ValueError:
        raise ModelError(f"{what} {word!r} is not a number", where=where) from None
    if not math.isfinite(value):
        raise ModelError(f"{what} {word!r} is not a finite number", where=where)
    return value


def _index(word: str, where: str, what: str = "point") -> int:
    try:
        index = int(word)
    except ValueError:
        raise ModelError(f"{what} index {word!r} is not a whole number", where=where) from None
    if not -2 ** 62 < index < 2 ** 62:
        raise ModelError(f"{what} index {word} is out of range", where=where)
    return index


def _stem(filename: str) -> str:
    base = filename.replace("\\", "/").rsplit("/", 1)[-1]
    return base.rsplit(".", 1)[0] or "creature"
