"""What a problem is: the protocols the time stepper (Steppable) and the runner (Problem) use,
implemented by the homogeneous problem (fem_gouge.point.PointProblem) and by the band and layer
problem (fem_gouge.band.BandProblem); and the two rules every problem applies alike: which
states are admissible and how large each unknown is for the error norm.  A band or layer
problem also offers profile() and field_writer(path) (fem_gouge.band_outputs, output)."""
from __future__ import annotations

from typing import Protocol

import numpy as np

A_ROUNDOFF = 1e-12          # a may not grow by more than round-off in a step (eq:adot3: da/dt <= 0)
S_MAGNITUDE_FLOOR = 1e-3    # times s0: |s| below it is measured against this floor (error norm)
VIOLATIONS = ("non-finite state", "chi <= 0", "a <= 0", "a increased (a must be non-increasing)",
              "Lambda <= 0")


class MeshOutputs:
    """The output half of problem.Problem for a problem on a mesh (BandProblem,
    ElasticLayerProblem), delegated to its outputs object (self.outputs: series rows, profiles,
    output fields) and written to XDMF on self.comm, self.mesh."""

    def take_series(self) -> dict:
        return self.outputs.take_series()

    def series_row(self) -> dict:
        return self.outputs.series_row()

    def output_fields(self) -> dict:
        return self.outputs.output_fields()

    def profile(self) -> dict:
        return self.outputs.profile()

    def field_writer(self, path):
        from .output import FieldWriter
        return FieldWriter(self.comm, self.mesh, self.output_fields, path)


class Steppable(Protocol):
    """What the time stepper (fem_gouge.stepping.AdaptiveStepper) asks of a problem.  A state
    is an array of the problem's locally owned entries; every method is collective on comm."""

    comm: object      # an mpi4py communicator, or fem_gouge.parallel.SELF for a serial problem

    def state(self) -> np.ndarray:
        """The accepted state."""

    def rate(self) -> np.ndarray:
        """du/dt = f(u) at the accepted state (the layout of state())."""

    def magnitude(self, u: np.ndarray) -> np.ndarray:
        """The size of each entry of u against which the relative tolerance is measured
        (magnitudes below)."""

    def error_blocks(self) -> list:
        """Groups of entries (slices of the state: one field, or the stress); the error norm
        is the worst block's root mean square rather than the worst entry, so that a sharp
        front crossing a few nodes does not set the step alone.  Optional: without it the norm
        is the worst entry's."""

    def try_step(self, t: float, h: float, base=None, guess=None, newton=None,
                 jacobian: str = "every") -> tuple:
        """Solve (u - base)/h = f(u) for the state at the end of the step by a Newton iteration
        from u = guess (None: the accepted state), each update dy passed to newton.check(k, dy)
        (a fem_gouge.stepping.NewtonTest) until it says converged or diverged.  jacobian
        'kept': df/du may be kept from an earlier state (simplified Newton), 'fresh': evaluated
        at the guess, 'every': at every iteration.  Returns (ok, iterations, reason): ok False
        when Newton fails (reason starting with "Newton") or the result is not admissible
        (VIOLATIONS)."""

    def trial_state(self) -> np.ndarray:
        """The result of the last successful try_step."""

    def accept(self, dt: float) -> None:
        """Make the trial state the accepted one; dt is the step's length."""


class Problem(Steppable, Protocol):
    """What the runner (fem_gouge.runner) asks of a problem besides stepping: its outputs and
    checkpoints."""

    scn: object                  # the Scenario it solves
    series_columns: tuple        # its series columns (units in fem_gouge.output.UNITS)
    series_batch: int            # accepted steps whose series rows are computed together

    def take_series(self) -> dict:
        """The series columns of the steps accepted since the last call ({column: array})."""

    def series_row(self) -> dict:
        """The series row of the accepted state."""

    def checkpoint_state(self) -> dict:
        """Everything needed to continue from the accepted state (fem_gouge.checkpoint)."""

    def restore_state(self, data: dict) -> None:
        """Continue from checkpoint_state()."""

    def stats(self) -> dict:
        """Counters for the run's summary."""


def magnitudes(P, chi, a, s, stz=None):
    """Error scales (chi^2, |a|, max(|s|, S_MAGNITUDE_FLOOR s0)) of chi, a and s: chi^2
    because gdot_pl ~ exp(-1/chi) (eq:D_pl) makes the error that matters the one in 1/chi;
    with the transient closure's stz = (Lambda, mu) also (|Lambda|, 1): gdot_pl is linear in
    Lambda, and an absolute error in mu = atanh(m) is the relative error of T - m ~ exp(-2 mu)."""
    out = (np.multiply(chi, chi), np.abs(a),
           np.maximum(np.abs(s), S_MAGNITUDE_FLOOR * P.s0))
    if stz is None:
        return out
    return out + (np.abs(stz[0]), np.ones_like(np.asarray(stz[1], dtype=float)))


def violations(chi, a=None, a_old=None, finite: bool = True, Lam=None) -> list:
    """Flags, in the order of VIOLATIONS, of a state that is not admissible: non-finite entries
    (finite=False says so from elsewhere), chi <= 0, a <= 0, a grown past a_old by more than
    round-off (a, a_old None: a is not an unknown), Lambda <= 0 (Lam None: the quasi-stationary
    closure).  Arrays of local entries."""
    chi = np.asarray(chi)
    a = None if a is None else np.asarray(a)
    Lam = None if Lam is None else np.asarray(Lam)
    finite = finite and np.isfinite(chi.sum()) and (a is None or np.isfinite(a.sum())) \
        and (Lam is None or np.isfinite(Lam.sum()))
    flags = [not finite, not chi.min(initial=np.inf) > 0]
    if a is None:
        flags += [False, False]
    else:
        grew = a_old is not None and bool((a - a_old * (1 + A_ROUNDOFF)).max(initial=-np.inf) > 0)
        flags += [not a.min(initial=np.inf) > 0, grew]
    return flags + [Lam is not None and not Lam.min(initial=np.inf) > 0]


def reason(flags) -> str:
    """The first violation flagged, '' if none."""
    return next((why for flag, why in zip(flags, VIOLATIONS) if flag), "")
