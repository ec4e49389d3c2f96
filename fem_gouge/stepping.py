"""Adaptive implicit (backward) Euler time stepping, shared by the 0-D, 1-D and 2-D problems.

The controller knows nothing of the physics.  A problem offers:

    comm                      an mpi4py communicator (None for a serial problem)
    state() -> ndarray        the locally owned entries of the accepted state
    atol() -> ndarray         absolute tolerance per entry (same layout as state())
    try_step(t, dt) -> (ok, newton_its, reason)
                              one implicit Euler step from the accepted state; ok is False when
                              Newton fails or the result is unphysical (reason says why)
    trial_state() -> ndarray  the result of the last successful try_step
    accept()                  make the trial state the accepted state

Local error of backward Euler: e = (dt/2) (f(u_new) - f(u_old)).  Because backward Euler makes
f(u_old) = (u_old - u_older)/dt_old exactly, e = (du - dt * du_old/dt_old)/2 needs no extra
residual evaluation.  The step is accepted when max_i |e_i| / (atol_i + rtol |u_i|) <= 1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


class StepSizeError(RuntimeError):
    """The step size fell below its floor: the run cannot continue."""


@dataclass
class StepperOptions:
    rtol: float = 1e-4            # relative local error per step
    dt_initial: float = 1e-3      # first step (s)
    dt_min: float = 1e-12         # floor (s): below it the run stops with StepSizeError
    dt_max: float = math.inf      # ceiling (s)
    growth_max: float = 2.0       # largest growth factor after an easy step
    shrink_min: float = 0.1       # smallest factor after an error rejection
    shrink_newton: float = 0.25   # factor after a failed Newton solve
    safety: float = 0.8
    fixed: bool = False           # constant dt = dt_initial, no error control (convergence studies)


@dataclass
class StepperState:
    """Everything needed to continue a run exactly (checkpoint/restart)."""
    t: float = 0.0
    dt: float = 0.0
    last_rate: np.ndarray | None = None   # du/dt of the last accepted step
    steps: int = 0
    rejected: int = 0
    newton_failures: int = 0
    newton_its: int = 0


@dataclass
class StepInfo:
    t: float
    dt: float
    newton_its: int
    milestone: float | None = None


@dataclass
class AdaptiveEuler:
    problem: object
    options: StepperOptions
    state: StepperState = field(default_factory=StepperState)

    def __post_init__(self):
        if self.state.dt == 0.0:
            self.state.dt = min(self.options.dt_initial, self.options.dt_max)

    def _allreduce_max(self, x: float) -> float:
        comm = getattr(self.problem, "comm", None)
        if comm is None or comm.size == 1:
            return x
        from mpi4py import MPI
        return comm.allreduce(x, op=MPI.MAX)

    def error_norm(self, u_old, u_new, dt) -> float:
        du = u_new - u_old
        if self.state.last_rate is None:
            local_err = np.zeros_like(du)
        else:
            local_err = 0.5 * (du - dt * self.state.last_rate)
        scale = self.problem.atol() + self.options.rtol * np.maximum(abs(u_old), abs(u_new))
        local = float(np.max(abs(local_err) / scale)) if du.size else 0.0
        return self._allreduce_max(local)

    def advance(self, t_stop: float):
        """Take one accepted step towards t_stop (never past it); return its StepInfo."""
        st, opt = self.state, self.options
        while True:
            remaining = t_stop - st.t
            dt = min(st.dt, remaining, opt.dt_max)
            # avoid a sliver of a step just before t_stop
            if remaining - dt < 1e-3 * dt:
                dt = remaining
            if dt < opt.dt_min:
                raise StepSizeError(f"step size {dt:.3g} s fell below dt_min = {opt.dt_min:.3g} s "
                                    f"at t = {st.t:.6g} s")
            u_old = self.problem.state()
            ok, its, reason = self.problem.try_step(st.t, dt)
            st.newton_its += its
            if not ok:
                st.newton_failures += 1
                st.rejected += 1
                if opt.fixed:
                    raise StepSizeError(f"fixed step dt = {dt:.3g} s failed at t = {st.t:.6g} s: {reason}")
                st.dt = dt * opt.shrink_newton
                if st.dt < opt.dt_min:
                    raise StepSizeError(f"step size fell below dt_min = {opt.dt_min:.3g} s at "
                                        f"t = {st.t:.6g} s; last failure: {reason}")
                continue
            u_new = self.problem.trial_state()
            if opt.fixed:
                factor = 1.0
            else:
                err = self.error_norm(u_old, u_new, dt)
                factor = opt.safety / math.sqrt(err) if err > 0 else opt.growth_max
                if err > 1.0:
                    st.rejected += 1
                    st.dt = dt * max(opt.shrink_min, factor)
                    continue
            self.problem.accept()
            st.last_rate = (u_new - u_old) / dt
            st.t = t_stop if dt == remaining else st.t + dt
            st.steps += 1
            if not opt.fixed:
                proposed = dt * min(opt.growth_max, max(opt.shrink_min, factor))
                clipped = dt < st.dt   # shortened to land on t_stop: says little about st.dt
                st.dt = st.dt if (clipped and factor >= 1.0) else proposed
            return StepInfo(t=st.t, dt=dt, newton_its=its,
                            milestone=t_stop if dt == remaining else None)

    def run(self, t_end: float, milestones=(), on_step=None):
        """Step to t_end, landing exactly on each milestone time; call on_step(StepInfo)."""
        stops = sorted(m for m in set(milestones) if self.state.t < m < t_end) + [t_end]
        for t_stop in stops:
            while self.state.t < t_stop:
                info = self.advance(t_stop)
                if on_step is not None:
                    on_step(info)
