"""Widths of level sets of nodal profiles (band width, comminuted width), shared by the
finite-element band and the finite-volume reference."""
from __future__ import annotations

import numpy as np


def level_set_width(y: np.ndarray, f: np.ndarray, level, above: bool = True):
    """Measure of {y : f_h(y) > level} (above) or {f_h < level}, f_h the piecewise linear
    interpolant of the nodal values f at the sorted nodes y.  f may hold several profiles in its
    rows (level then one value per row, or one for all): the widths of each, as an array."""
    f = np.asarray(f, dtype=float)
    if y.size < 2:
        return 0.0 if f.ndim == 1 else np.zeros(f.shape[0])
    level = np.asarray(level, dtype=float)
    g = (f - level[..., None]) if f.ndim > 1 and level.ndim else (f - level)
    if not above:
        g = -g
    # per interval: length * (g0+ + g1+) / (|g0| + |g1|) -- the whole interval where g > 0 at
    # both ends, nothing where g <= 0 at both, the part beyond the zero crossing otherwise
    positive, size = np.maximum(g, 0.0), np.abs(g)
    num = positive[..., :-1] + positive[..., 1:]
    den = size[..., :-1] + size[..., 1:]
    fraction = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
    width = fraction @ np.diff(y)
    return float(width) if f.ndim == 1 else width


def level_set_reach(x: np.ndarray, f: np.ndarray, level: float, start: float) -> float:
    """How far {x >= start : f(x) > level} reaches beyond start (level > 0, f >= 0 at the sorted
    nodes x): the largest such x minus start, the last crossing found between its two nodes by
    interpolating log f linearly (f linearly where the node beyond has f = 0): a front across
    which f drops by decades within a cell then moves smoothly rather than node by node; 0 if
    the set is empty."""
    x, f = np.asarray(x, dtype=float), np.asarray(f, dtype=float)
    above = np.flatnonzero((f > level) & (x >= start))
    if above.size == 0:
        return 0.0
    i = int(above[-1])
    if i == len(x) - 1:
        return float(x[i] - start)
    f0, f1 = f[i], f[i + 1]
    fraction = (np.log(f0 / level) / np.log(f0 / f1) if f1 > 0.0
                else (f0 - level) / (f0 - f1))
    return float(x[i] + (x[i + 1] - x[i]) * fraction - start)


def integral_width(thickness: float, mean: float, mean_square: float) -> float:
    """The width of a band from two domain means of its rate g >= 0 over a layer of this
    thickness: thickness <g>^2 / <g^2>, the width of a band of uniform rate (the whole
    thickness for a uniform g, 0 for g = 0).  Integrals, not one line's nodes: it moves
    smoothly under mesh refinement where a half-maximum width along one line picks up the
    cell-scale raggedness of a 2-D rate."""
    return thickness * mean * mean / mean_square if mean_square > 0.0 else 0.0
