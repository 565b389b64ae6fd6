"""A base for the engine's frozen settings dataclasses: plain JSON-able dicts both ways."""

from __future__ import annotations

import math
from dataclasses import asdict, fields

import numpy as np


def finite_number(v) -> bool:
    """A finite JSON number: an int or a float, not a bool, NaN, an infinity or an int too large
    for a float."""
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _numbers_only(values: list, kinds) -> bool:
    """Every item of `values` is of one of `kinds`, none a bool: by the items' types, so a long
    list costs one pass in C."""
    return all(issubclass(t, kinds) and not issubclass(t, bool) for t in set(map(type, values)))


def finite_numbers(values, length: int):
    """`values` as a float64 array if it is a list of `length` finite numbers (each as
    finite_number has it), else None."""
    if not (isinstance(values, list) and len(values) == length
            and _numbers_only(values, (int, float))):
        return None
    try:
        array = np.array(values, dtype=np.float64)
    except OverflowError:
        return None
    return array if np.isfinite(array).all() else None


def whole_numbers(values: list, low: int, high: int):
    """`values` as an int64 array if every item is a whole number in [low, high], else None."""
    if not _numbers_only(values, int):
        return None
    try:
        array = np.array(values, dtype=np.int64)
    except OverflowError:
        return None
    return array if ((array >= low) & (array <= high)).all() else None


def whole_number(v) -> bool:
    """A JSON whole number: an int, not a bool."""
    return isinstance(v, int) and not isinstance(v, bool)


class Params:
    """Mixin for a frozen dataclass whose fields are numbers or flags with defaults, and whose
    check() raises ValueError naming a value out of range."""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict):
        """Known keys only, each of its default's kind (JSON has no int/float split: a whole
        number is an int), checked; ValueError names the first bad one."""
        if not isinstance(d, dict):
            raise ValueError(f"must be an object, not {d!r}")
        defaults, values = cls(), {}
        for f in fields(cls):
            if f.name not in d:
                continue
            v, default = d[f.name], getattr(defaults, f.name)
            if isinstance(default, bool):
                if not isinstance(v, bool):
                    raise ValueError(f"{f.name} must be true or false, not {v!r}")
            elif not (finite_number(v) and (isinstance(default, float) or float(v).is_integer())):
                kind = "a number" if isinstance(default, float) else "a whole number"
                raise ValueError(f"{f.name} must be {kind}, not {v!r}")
            values[f.name] = type(default)(v)
        params = cls(**values)
        params.check()
        return params
