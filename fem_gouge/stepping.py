"""Adaptive implicit time stepping (backward Euler or variable-step BDF2), shared by the 0-D,
1-D and 2-D problems.

The controller knows nothing of the physics.  A problem offers:

    comm                      an mpi4py communicator (None for a serial problem)
    state() -> ndarray        the locally owned entries of the accepted state
    magnitude(u) -> ndarray   the size of each entry of u against which the relative tolerance
                              is measured (same layout as state()); e.g. |s| with a floor, chi^2
                              for chi (gdot_pl ~ exp(-1/chi) makes d ln gdot_pl = dchi/chi^2)
    try_step(t, h, base=None) -> (ok, newton_its, reason)
                              solve  (u - base)/h = f(u)  for the state at the end of the step,
                              base=None meaning the accepted state (a backward Euler step of size
                              h).  BDF2 is this same solve with base and h from the history.
                              ok is False when Newton fails or the result is unphysical.
    error_blocks() -> [index arrays]   (optional) groups of local entries (e.g. one field, or
                              the stress); the error is then the worst block's root mean square
                              rather than the worst entry, as ODE codes measure it, so that a
                              sharp front crossing a few nodes does not set the step alone
    trial_state() -> ndarray  the result of the last successful try_step
    accept(dt)                make the trial state the accepted state; dt is the step's length

Both methods write the time derivative at the new time as udot = (u - base)/h:
  backward Euler: base = u_n, h = dt;
  BDF2 (step ratio w = dt/dt_n): udot = a0 u + a1 u_n + a2 u_{n-1}, a0 = (1+2w)/((1+w) dt),
  a1 = -(1+w)/dt, a2 = w^2/((1+w) dt); so h = 1/a0 and base = -(a1 u_n + a2 u_{n-1})/a0.

Local error estimates (the step is accepted when the scaled error |e_i| / (rtol magnitude_i),
its maximum or its block-wise root mean square, is <= 1):
  backward Euler: e = (dt/2)(f(u_new) - f(u_n)) = (du - dt du_n/dt_n)/2, since backward Euler
  makes f(u_n) = (u_n - u_{n-1})/dt_n exactly;
  BDF2: Milne's device, e = C/(C + P) |u_new - u_pred| with u_pred the quadratic extrapolation
  of the last three states, C u''' the method's local error and P u''' the extrapolation's.

Why not PETSc TS, which has BDF and adaptivity: the same controller drives the 0-D problem (three
numbers, no PETSc objects), it lands exactly on the output strains, and its whole state is a few
arrays, so a checkpoint continues a run bit for bit; TS keeps its BDF history and adaptor state
internal, where petsc4py 3.18 cannot save and restore them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


class StepSizeError(RuntimeError):
    """The step size fell below its floor: the run cannot continue."""


METHODS = ("bdf2", "euler")


@dataclass
class StepperOptions:
    method: str = "bdf2"          # 'bdf2' or 'euler' (backward Euler)
    rtol: float = 1e-4            # relative local error per step
    dt_initial: float = 1e-3      # first step (s)
    dt_min: float = 1e-12         # floor (s): below it the run stops with StepSizeError
    dt_max: float = math.inf      # ceiling (s)
    growth_max: float = 2.0       # largest growth factor (BDF2 is zero-stable below 2.414)
    shrink_min: float = 0.1       # smallest factor after an error rejection
    shrink_newton: float = 0.25   # factor after a failed Newton solve
    safety: float = 0.8
    fixed: bool = False           # constant dt = min(dt_initial, dt_max), no error control


@dataclass
class StepperState:
    """Everything needed to continue a run exactly (checkpoint/restart)."""
    t: float = 0.0
    dt: float = 0.0
    history: list = field(default_factory=list)   # [(t, u)] of the last accepted states, newest last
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


def _lagrange_extrapolate(ts, us, t):
    """Value at t of the polynomial through the points (ts[i], us[i])."""
    out = np.zeros_like(us[0])
    for i, (ti, ui) in enumerate(zip(ts, us)):
        w = 1.0
        for j, tj in enumerate(ts):
            if j != i:
                w *= (t - tj) / (ti - tj)
        out = out + w * ui
    return out


@dataclass
class AdaptiveStepper:
    problem: object
    options: StepperOptions
    state: StepperState = field(default_factory=StepperState)

    def __post_init__(self):
        if self.options.method not in METHODS:
            raise ValueError(f"unknown time integrator {self.options.method!r}; expected one of "
                             f"{', '.join(METHODS)}")
        if self.state.dt == 0.0:
            self.state.dt = min(self.options.dt_initial, self.options.dt_max)
        if not self.state.history:
            self.state.history = [(self.state.t, self.problem.state())]

    def _allreduce_max(self, x: float) -> float:
        comm = getattr(self.problem, "comm", None)
        if comm is None or comm.size == 1:
            return x
        from mpi4py import MPI
        return comm.allreduce(x, op=MPI.MAX)

    def _scaled_max(self, e, u_old, u_new) -> float:
        m = self.problem.magnitude
        ratio = abs(e) / (self.options.rtol * np.maximum(m(u_old), m(u_new)))
        blocks = getattr(self.problem, "error_blocks", None)
        if blocks is None:
            return self._allreduce_max(float(np.max(ratio)) if ratio.size else 0.0)
        # root mean square within each block (a field, or the stress), the worst block counts
        local = np.array([[np.sum(ratio[b] ** 2), np.size(b)] for b in blocks()], dtype=float)
        comm = getattr(self.problem, "comm", None)
        if comm is not None and comm.size > 1:
            local = comm.allreduce(local)
        return float(np.max(np.sqrt(local[:, 0] / np.maximum(local[:, 1], 1))))

    def _uses_bdf2(self) -> bool:
        return self.options.method == "bdf2" and len(self.state.history) >= 2

    def _step_formula(self, dt):
        """(h, base) of the implicit solve for a step of length dt."""
        hist = self.state.history
        if not self._uses_bdf2():
            return dt, None
        (t1, u1), (t0, u0) = hist[-2], hist[-1]
        w = dt / (t0 - t1)
        a0 = (1 + 2 * w) / ((1 + w) * dt)
        a1 = -(1 + w) / dt
        a2 = w * w / ((1 + w) * dt)
        return 1.0 / a0, -(a1 * u0 + a2 * u1) / a0

    def error_norm(self, u_new, dt) -> float:
        hist = self.state.history
        t_n, u_n = hist[-1]
        if self._uses_bdf2() and len(hist) >= 3:
            ts = [t for t, _ in hist[-3:]]
            us = [u for _, u in hist[-3:]]
            t_new = t_n + dt
            u_pred = _lagrange_extrapolate(ts, us, t_new)
            # method error constant: BDF2 derivative formula applied to (t - t_new)^3/6
            h, _ = self._step_formula(dt)
            tm1 = ts[-2]
            w = dt / (t_n - tm1)
            a1, a2 = -(1 + w) / dt, w * w / ((1 + w) * dt)
            c_method = abs(h * (a1 * (-dt) ** 3 + a2 * (tm1 - t_new) ** 3) / 6.0)
            c_pred = abs((t_new - ts[2]) * (t_new - ts[1]) * (t_new - ts[0])) / 6.0
            e = c_method / (c_method + c_pred) * (u_new - u_pred)
        elif len(hist) >= 2:
            (t_m, u_m) = hist[-2]
            e = 0.5 * ((u_new - u_n) - dt * (u_n - u_m) / (t_n - t_m))
        else:
            e = np.zeros_like(u_new)   # first step: no history to estimate from
        return self._scaled_max(e, u_n, u_new)

    def advance(self, t_stop: float) -> StepInfo:
        """Take one accepted step towards t_stop (never past it); return its StepInfo."""
        st, opt = self.state, self.options
        while True:
            remaining = t_stop - st.t
            dt = min(st.dt, remaining, opt.dt_max)
            if remaining - dt < 1e-3 * dt:   # no sliver of a step just before t_stop
                dt = remaining
            if dt < opt.dt_min:
                raise StepSizeError(f"step size {dt:.3g} s fell below dt_min = {opt.dt_min:.3g} s "
                                    f"at t = {st.t:.6g} s")
            h, base = self._step_formula(dt)
            ok, its, reason = self.problem.try_step(st.t, h, base=base)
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
            factor = 1.0
            if not opt.fixed:
                err = self.error_norm(u_new, dt)
                order = 3.0 if self._uses_bdf2() else 2.0
                factor = opt.safety * err ** (-1.0 / order) if err > 0 else opt.growth_max
                if err > 1.0:
                    st.rejected += 1
                    st.dt = dt * max(opt.shrink_min, factor)
                    continue
            self.problem.accept(dt)
            landed = dt == remaining
            st.t = t_stop if landed else st.t + dt
            st.history = (st.history + [(st.t, u_new)])[-3:]
            st.steps += 1
            if not opt.fixed:
                proposed = dt * min(opt.growth_max, max(opt.shrink_min, factor))
                clipped = dt < st.dt   # shortened to land on t_stop: says little about st.dt
                st.dt = st.dt if (clipped and factor >= 1.0) else proposed
            return StepInfo(t=st.t, dt=dt, newton_its=its, milestone=t_stop if landed else None)

    def run(self, t_end: float, milestones=(), on_step=None):
        """Step to t_end, landing exactly on each milestone time; call on_step(StepInfo)."""
        stops = sorted(m for m in set(milestones) if self.state.t < m < t_end) + [t_end]
        for t_stop in stops:
            while self.state.t < t_stop:
                info = self.advance(t_stop)
                if on_step is not None:
                    on_step(info)
