"""Widths of level sets of nodal profiles (band width, comminuted width), shared by the
finite-element band and the finite-volume reference."""
from __future__ import annotations

import numpy as np


def level_set_width(y: np.ndarray, f: np.ndarray, level: float, above: bool = True) -> float:
    """Measure of {y : f_h(y) > level} (above) or {f_h < level}, f_h the piecewise linear
    interpolant of the nodal values f at the sorted nodes y."""
    if y.size < 2:
        return 0.0
    g = (f - level) if above else (level - f)
    # per interval: length * (g0+ + g1+) / (|g0| + |g1|) -- the whole interval where g > 0 at
    # both ends, nothing where g <= 0 at both, the part beyond the zero crossing otherwise
    positive, size = np.maximum(g, 0.0), np.abs(g)
    num, den = positive[:-1] + positive[1:], size[:-1] + size[1:]
    fraction = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
    return float(np.dot(np.diff(y), fraction))
