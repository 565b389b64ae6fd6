"""Gene codes: the 16-bit code of a value in [-1, 1] (paper §5.2, K = 16)."""

from __future__ import annotations

import numpy as np

CODE_MAX = (1 << 16) - 1


def decode(codes) -> np.ndarray:
    """16-bit codes -> values in [-1, 1]: 0 -> -1, 65535 -> 1, evenly spaced."""
    return np.asarray(codes, dtype=np.float64) * (2.0 / CODE_MAX) - 1.0


def encode(values) -> np.ndarray:
    """Values in [-1, 1] -> the nearest 16-bit codes (values outside are clipped)."""
    v = np.clip(np.asarray(values, dtype=np.float64), -1.0, 1.0)
    return np.rint((v + 1.0) * (CODE_MAX / 2.0)).astype(np.uint16)
