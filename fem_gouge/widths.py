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
