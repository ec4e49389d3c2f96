"""What a problem is: the protocol the time stepper (fem_gouge.stepping) and the runner
(fem_gouge.runner) use, implemented by the homogeneous problem (fem_gouge.point.PointProblem)
and by the band and layer problem (fem_gouge.band.BandProblem); and the two rules every problem
applies alike: which states are admissible and how large each unknown is for the error norm."""
from __future__ import annotations

from typing import Protocol

import numpy as np

A_ROUNDOFF = 1e-12          # a may not grow by more than round-off in a step (eq:adot3: da/dt <= 0)
S_MAGNITUDE_FLOOR = 1e-3    # times s0: |s| below it is measured against this floor (error norm)
VIOLATIONS = ("non-finite state", "chi <= 0", "a <= 0", "a increased (a must be non-increasing)")


class Problem(Protocol):
    """The stepping protocol (the layout of a state is the problem's own: its locally owned
    entries; every method is collective on comm)."""

    comm: object                 # mpi4py communicator (MPI.COMM_SELF for a serial problem)
    series_columns: tuple        # the problem's series columns (fem_gouge.series.UNITS names)
    series_batch: int            # accepted steps whose series rows are computed together

    def state(self) -> np.ndarray:
        """The accepted state."""

    def rate(self) -> np.ndarray:
        """du/dt = f(u) at the accepted state."""

    def magnitude(self, u: np.ndarray) -> np.ndarray:
        """The size of each entry of u against which the relative tolerance is measured."""

    def error_blocks(self) -> list:
        """Slices of the state whose RMS errors are compared (the worst block counts)."""

    def try_step(self, t: float, h: float, base=None, guess=None, newton=None,
                 jacobian: str = "every") -> tuple:
        """Solve (u - base)/h = f(u) by Newton from guess: (ok, iterations, reason)."""

    def trial_state(self) -> np.ndarray:
        """The result of the last successful try_step."""

    def accept(self, dt: float) -> None:
        """Make the trial state the accepted one."""

    def take_series(self) -> dict:
        """The series columns of the steps accepted since the last call."""

    def series_row(self) -> dict:
        """The series row of the accepted state."""

    def checkpoint_state(self) -> dict:
        """Everything needed to continue from the accepted state."""

    def restore_state(self, data: dict) -> None:
        """Continue from checkpoint_state()."""

    def stats(self) -> dict:
        """Counters for the run's summary."""


def magnitudes(P, chi, a, s):
    """Error scales (chi^2, |a|, max(|s|, S_MAGNITUDE_FLOOR s0)) of chi, a and s: chi^2
    because gdot_pl ~ exp(-1/chi) (eq:D_pl) makes the error that matters the one in 1/chi."""
    return (np.multiply(chi, chi), np.abs(a),
            np.maximum(np.abs(s), S_MAGNITUDE_FLOOR * P.s0))


def violations(chi, a=None, a_old=None, finite: bool = True) -> list:
    """Flags, in the order of VIOLATIONS, of a state that is not admissible: non-finite entries
    (finite=False says so from elsewhere), chi <= 0, a <= 0, a grown past a_old by more than
    round-off (a, a_old None: a is not an unknown).  Arrays of local entries."""
    chi = np.asarray(chi)
    a = None if a is None else np.asarray(a)
    finite = finite and np.isfinite(chi.sum()) and (a is None or np.isfinite(a.sum()))
    flags = [not finite, not chi.min(initial=np.inf) > 0]
    if a is None:
        return flags + [False, False]
    grew = a_old is not None and bool((a - a_old * (1 + A_ROUNDOFF)).max(initial=-np.inf) > 0)
    return flags + [not a.min(initial=np.inf) > 0, grew]


def reason(flags) -> str:
    """The first violation flagged, '' if none."""
    return next((why for flag, why in zip(flags, VIOLATIONS) if flag), "")
