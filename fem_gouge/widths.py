"""Widths of level sets of nodal profiles (band width, comminuted width), shared by the
finite-element band and the finite-volume reference."""
from __future__ import annotations

import numpy as np


def level_set_width(y: np.ndarray, f: np.ndarray, level: float, above: bool = True) -> float:
    """Measure of {y : f_h(y) > level} (above) or {f_h < level}, f_h the piecewise linear
    interpolant of the nodal values f at the sorted nodes y."""
    g = (f - level) if above else (level - f)
    if y.size < 2:
        return 0.0
    g0, g1, length = g[:-1], g[1:], np.diff(y)
    width = np.where((g0 > 0) & (g1 > 0), length, 0.0)
    one = (g0 > 0) ^ (g1 > 0)
    gp, gn = np.maximum(g0, g1), np.minimum(g0, g1)
    with np.errstate(invalid="ignore", divide="ignore"):
        width = width + np.where(one, length * gp / (gp - gn), 0.0)
    return float(width.sum())
