"""Small numerical tools shared by the problems and the verification code: complex-step
derivatives (exact to round-off: no subtraction, so no truncation or cancellation error) and
the positivity damping of a Newton update."""
from __future__ import annotations

import numpy as np

COMPLEX_STEP = 1e-30        # relative complex step; exact to round-off for any small value
POSITIVITY_FLOOR = 1e-4     # the damping factor is halved down to this, at most


def complex_step(f, x, h):
    """d f / d x at x by a complex step of size h (arrays broadcast): Im f(x + i h) / h.  f must
    be analytic and accept complex input (every law of fem_gouge.laws is)."""
    return np.imag(f(x + 1j * h)) / h


def complex_step_jacobian(f, u, floor: float = 1e-250) -> np.ndarray:
    """The dense Jacobian df/du of a vector function by complex steps, column j from the step
    COMPLEX_STEP * max(|u_j|, floor) along e_j."""
    u = np.asarray(u, dtype=float)
    J = np.empty((u.size, u.size))
    for j in range(u.size):
        h = COMPLEX_STEP * max(abs(u[j]), floor)
        up = u.astype(complex)
        up[j] += 1j * h
        J[:, j] = np.imag(f(up)) / h
    return J


def positive_fraction(x: np.ndarray, dx: np.ndarray) -> float:
    """The damping factor lam of a Newton update x -> x + lam dx that keeps every entry of x
    positive: 1 if the full update does, else halved until it does (not below POSITIVITY_FLOOR,
    where the step is left to fail)."""
    if (x + dx).min(initial=np.inf) > 0.0:
        return 1.0
    lam = 1.0
    while lam > POSITIVITY_FLOOR and np.any(x + lam * dx <= 0.0):
        lam *= 0.5
    return lam
