"""Adaptive implicit time stepping, shared by the 0-D, 1-D and 2-D problems: the backward
differentiation formulas of orders 1 to 5 in the quasi-constant step-size form of Shampine &
Reichelt (The MATLAB ODE suite, SIAM J. Sci. Comput. 18, 1997; the algorithm of MATLAB's ode15s
and SciPy's BDF), with a simplified Newton iteration whose Jacobian is kept over many steps.

Methods (the scenario option `integrator`):
  'ndf'    variable order 1..5 with the Klopfenstein-Shampine NDF coefficients at orders 2-4
           (the default, as ode15s): the order and the step follow the local error
  'bdf'    variable order 1..5, plain BDF
  'bdf2'   variable order 1..2
  'euler'  backward Euler (order 1 only)

The controller knows nothing of the physics: it asks a problem only what
fem_gouge.problem.Steppable lists (state, rate, magnitude, error_blocks, try_step,
trial_state, accept and its communicator).

The BDF of order k with constant step h, written with the backward differences D^j u_n stored
(scaled by h^j) in the rows of D, predicts u_pred = sum_{j<=k} D^j u_n and solves
    (u - base)/c = f(u),   c = h / gamma_k,   base = u_pred - sum_{j=1..k} gamma_j D^j u_n / gamma_k,
gamma_j = sum_{i<=j} 1/i.  The local error is e = (u - u_pred) / (k + 1); the step is accepted
when its scaled norm |e_i| / (rtol max(magnitude(u_n), magnitude(u))_i) is <= 1.  A step size
change rescales D (the interpolating polynomial is kept, `change_D`), so the step is changed only
every k + 1 steps, or when a step is rejected (then by safety_rejected x the estimate, so that the
k + 1 steps before the next change are unlikely to fail) or must land on an output time; the
order moves by at most one after k + 1 equal steps, to the neighbour order that allows the
largest next step.
Newton stops when the update, times the convergence rate, is below newton_tol in the same scaled
norm (NewtonTest), or fails when it converges too slowly; then a fresh Jacobian is tried, then
full Newton from the accepted state, then the step is halved.  A result the problem rejects as unphysical (chi <= 0, a increasing)
is retried at order 1, where backward Euler keeps chi > 0 and a non-increasing.

With fixed steps (no error control) the order rises from 1 to the method's highest one after
k + 1 steps at each order, and Newton converges to newton_rtol; the low-order start then limits
the global order to 2 unless the solution is polynomial there (as in the elastic loading), so
fixed steps serve 'euler' and 'bdf2' (order and Richardson studies).

Why not PETSc TS, which has BDF and adaptivity: the same controller drives the 0-D problem (three
numbers, no PETSc objects), it lands exactly on the output strains, and its whole state is a few
arrays, so a checkpoint continues a run bit for bit; TS keeps its BDF history and adaptor state
internal, where petsc4py 3.18 cannot save and restore them (and TSBDF has a fixed order).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from operator import truediv

import numpy as np


class StepSizeError(RuntimeError):
    """The step size fell below its floor: the run cannot continue."""


MAX_ORDER = 5
GAMMA = np.concatenate([[0.0], np.cumsum(1.0 / np.arange(1, MAX_ORDER + 1))])
# Klopfenstein-Shampine NDF coefficients (Shampine & Reichelt 1997; ode15s, SciPy) for orders 2-4;
# order 1 keeps kappa = 0 (backward Euler: chi > 0 and a non-increasing), order 5 is the BDF
KAPPA_NDF = np.array([0.0, 0.0, -1.0 / 9.0, -0.0823, -0.0415, 0.0, 0.0])
# method -> (highest order, kappa per order, (factor, cap) of StepperOptions.newton_tol)
METHODS = {"ndf": (5, KAPPA_NDF, (5.0, 0.1)), "bdf": (5, np.zeros(7), (5.0, 0.1)),
           "bdf2": (2, np.zeros(7), (1.0, 0.03)), "euler": (1, np.zeros(7), (1.0, 0.03))}
NEWTON_MAX_IT = 4                                # adaptive steps: iterations before giving up


@dataclass
class StepperOptions:
    """The stepper's settings.  The first eight have no defaults: a run's come from its
    scenario's [solver] table (fem_gouge.scenario.SolverOptions.stepper_options), which holds
    the one set of defaults; the rest are constants of the algorithm."""
    method: str                   # a key of METHODS
    rtol: float                   # relative local error per step
    dt_initial: float             # first step (s)
    dt_min: float                 # floor (s): below it the run stops with StepSizeError
    dt_max: float                 # ceiling (s)
    fixed: bool                   # constant dt = min(dt_initial, dt_max), no error control
    newton_rtol: float            # fixed steps: Newton's relative accuracy
    newton_max_it: int            # full Newton (fixed steps, last resort): iteration limit
    growth_max: float = 10.0      # largest step growth factor
    shrink_min: float = 0.2       # smallest factor after an error rejection
    shrink_newton: float = 0.5    # factor after a failed Newton solve
    safety: float = 0.9
    # extra factor on the step after an error rejection: the retried step and the k + 1 equal
    # steps after it then rarely fail again (measured in benchmarks/README.md: at the same errors
    # ~30 % fewer rejections and ~8 % less time than 1, as SciPy's BDF has it)
    safety_rejected: float = 0.6

    @property
    def max_order(self) -> int:
        return METHODS[self.method][0]

    def coefficients(self):
        """(alpha, error_const) per order: alpha_k = (1 - kappa_k) gamma_k and the error
        e = error_const_k (u - u_pred), error_const_k = kappa_k gamma_k + 1/(k + 1)."""
        kappa = METHODS[self.method][1][:MAX_ORDER + 2]
        gamma = np.concatenate([GAMMA, [GAMMA[-1] + 1.0 / (MAX_ORDER + 1)]])
        return (1.0 - kappa) * gamma, kappa * gamma + 1.0 / np.arange(1, MAX_ORDER + 3)

    @property
    def newton_tol(self) -> float:
        """Newton tolerance in units of the error norm: SciPy's BDF (and RADAU5's) form
        max(10 eps/rtol, min(c, f sqrt(rtol))), c = 0.03 for f = 1 as SciPy has it.  The
        variable-order methods use f = 5 with CVODE's cap c = 0.1 (0.07 instead of 0.014 at
        rtol 2e-4: 10-20 % fewer Newton iterations, the same errors at every rtol of the
        work-precision ladder); backward Euler and BDF2 keep SciPy's, since their cruder
        predictor makes an early stop pollute the error estimate (euler at rtol 1e-4: 4x the
        steps with f = 5; benchmarks/README.md).  With fixed steps the norm is scaled by
        newton_rtol instead of rtol, and the tolerance is 1."""
        if self.fixed:
            return 1.0
        factor, cap = METHODS[self.method][2]
        return max(10 * np.finfo(float).eps / self.rtol, min(cap, factor * self.rtol ** 0.5))


@dataclass
class StepperState:
    """Everything needed to continue a run exactly (checkpoint/restart)."""
    t: float = 0.0
    h: float = 0.0                 # the step size of D
    order: int = 1
    n_equal_steps: int = 0         # steps taken with this h and order
    D: np.ndarray | None = None    # (MAX_ORDER + 3, n) scaled backward differences, D[0] = u_n
    steps: int = 0
    rejected: int = 0
    newton_failures: int = 0
    newton_its: int = 0
    newton_rate: float = 1.0       # NewtonTest's convergence rate, carried over


@dataclass
class StepInfo:
    t: float
    dt: float
    newton_its: int
    milestone: float | None = None
    step: int = 0                  # the number of accepted steps, this one included


@functools.lru_cache(maxsize=None)
def _indices(order: int):
    """(i as a column, j as a row) = 1..order, the indices of Shampine & Reichelt's R."""
    return np.arange(1.0, order + 1)[:, None], np.arange(1.0, order + 1)


def _rescale_matrix(order: int, factor: float) -> np.ndarray:
    """Shampine & Reichelt's R: D_new = (R U)^T D for a step size change by `factor`, U = R(1)."""
    i, j = _indices(order)
    M = np.zeros((order + 1, order + 1))
    M[1:, 1:] = (i - 1 - factor * j) / i
    M[0] = 1.0
    return np.cumprod(M, axis=0)


_unit_rescale = functools.lru_cache(maxsize=None)(lambda order: _rescale_matrix(order, 1.0))


def change_D(D: np.ndarray, order: int, factor: float):
    """Rescale the differences D (in place) from step h to factor * h."""
    RU = _rescale_matrix(order, factor) @ _unit_rescale(order)
    D[:order + 1] = RU.T @ D[:order + 1]


class NewtonTest:
    """Convergence test of one step's Newton iteration, CVODE's (Hindmarsh et al., ACM TOMS 31,
    2005, Sec. 2.1): with |dy_k| the norm of the k-th update and the convergence rate
    rate = max(0.3 rate, |dy_k| / |dy_{k-1}|) carried over from step to step (1 after a fresh
    Jacobian), converged when min(1, rate) |dy_k| <= tol, failed when |dy_k| > 2 |dy_{k-1}|,
    when even the remaining iterations at this rate would not get below tol (SciPy's test: the
    stepper then tries a fresh Jacobian at once), or after max_it updates.  So a step whose first update is already small (a good predictor, a
    good Jacobian) takes one iteration.  norm: dy (local entries) -> float, collective."""

    CONTINUE, CONVERGED, DIVERGED = 0, 1, -1

    def __init__(self, norm, tol: float, max_it: int, rate: float = 1.0, patient: bool = False):
        self.norm, self.tol, self.max_it, self.rate = norm, tol, max_it, rate
        self.patient = patient       # True: fail only after max_it (a damped start may grow)
        self._previous = None

    def check(self, k: int, dy) -> int:
        """Verdict after the k-th update dy (k = 1, 2, ...)."""
        size = self.norm(dy)
        previous, self._previous = self._previous, size
        if previous is not None:
            self.rate = max(0.3 * self.rate, size / max(previous, 1e-300))
        if min(1.0, self.rate) * size <= self.tol:
            return self.CONVERGED
        if k >= self.max_it:
            return self.DIVERGED
        if not self.patient and previous is not None and (
                size > 2.0 * previous
                or (self.rate < 1 and self.rate ** (self.max_it - k) * size > self.tol)):
            return self.DIVERGED
        return self.CONTINUE


@dataclass
class AdaptiveStepper:
    problem: object
    options: StepperOptions
    state: StepperState = field(default_factory=StepperState)

    def __post_init__(self):
        if self.options.method not in METHODS:
            raise ValueError(f"unknown time integrator {self.options.method!r}; expected one of "
                             f"{', '.join(METHODS)}")
        st = self.state
        if st.D is None:
            u0 = self.problem.state()
            st.h = min(self.options.dt_initial, self.options.dt_max)
            st.D = np.zeros((MAX_ORDER + 3, u0.size))
            st.D[0] = u0
            st.D[1] = st.h * self.problem.rate()
        self._alpha, self._error_const = self.options.coefficients()
        self._newton_tol = self.options.newton_tol
        blocks = getattr(self.problem, "error_blocks", None)
        self._blocks = blocks() if blocks is not None else None
        if self._blocks is not None:
            n = self.state.D.shape[1]
            self._ratio = np.empty(n)        # e / scale of _norm, and views of its blocks
            self._ratio_blocks = [self._ratio[b] for b in self._blocks]
            self._block_sizes = [max(len(range(n)[b]), 1) for b in self._blocks]
        comm = self.problem.comm
        self._comm = comm if comm.size > 1 else None      # None: norms without reductions

    # --- norms ---------------------------------------------------------------------------------
    def _norm(self, e, scale) -> float:
        """max |e_i|/scale_i, or with error blocks the worst block's root mean square
        (collective)."""
        if self._blocks is None:
            ratio = e / scale
            local = float(np.max(np.abs(ratio))) if ratio.size else 0.0
            if self._comm is not None:
                from mpi4py import MPI
                return self._comm.allreduce(local, op=MPI.MAX)
            return local
        np.divide(e, scale, out=self._ratio)
        sums = [r @ r for r in self._ratio_blocks]
        if self._comm is None:
            return math.sqrt(max(map(truediv, sums, self._block_sizes)))
        local = np.concatenate([sums, self._block_sizes])
        total = self._comm.allreduce(local)
        k = len(sums)
        return float(np.sqrt(np.max(total[:k] / np.maximum(total[k:], 1))))

    def _tolerance(self) -> float:
        return self.options.newton_rtol if self.options.fixed else self.options.rtol

    # --- one step ------------------------------------------------------------------------------
    def _set_h(self, h_new: float):
        st = self.state
        change_D(st.D, st.order, h_new / st.h)
        st.h = h_new
        st.n_equal_steps = 0

    def _solve(self, order: int, h: float, jacobian: str):
        """Newton for the order-`order` step of size h from the differences D: from the
        predictor with the kept or a fresh Jacobian, or ('every') as a last resort full Newton
        from the accepted state with up to newton_max_it iterations."""
        st, opt = self.state, self.options
        D = st.D
        u_pred = D[:order + 1].sum(axis=0)
        psi = GAMMA[1:order + 1] @ D[1:order + 1] / self._alpha[order]
        scale = self._tolerance() * self.problem.magnitude(u_pred)
        patient = jacobian == "every"
        test = NewtonTest(lambda dy: self._norm(dy, scale), self._newton_tol,
                          opt.newton_max_it if patient or opt.fixed else NEWTON_MAX_IT,
                          rate=st.newton_rate if jacobian == "kept" else 1.0, patient=patient)
        ok, its, reason = self.problem.try_step(st.t, h / self._alpha[order], base=u_pred - psi,
                                                guess=None if patient else u_pred, newton=test,
                                                jacobian=jacobian)
        st.newton_its += its
        st.newton_rate = test.rate
        return ok, its, reason, u_pred

    def advance(self, t_stop: float) -> StepInfo:
        """Take one accepted step towards t_stop (never past it); return its StepInfo."""
        st, opt = self.state, self.options
        landing_from = None          # the step size before it was cut to land on t_stop
        order = st.order
        ladder = ("fresh", "every") if opt.fixed else ("kept", "fresh", "every")
        while True:
            remaining = t_stop - st.t
            if st.h > opt.dt_max:
                self._set_h(opt.dt_max)
            if st.h >= remaining or remaining - st.h < 1e-3 * st.h:   # no sliver before t_stop
                if landing_from is None:
                    landing_from = st.h
                self._set_h(remaining)
            h = st.h
            if h < opt.dt_min:
                raise StepSizeError(f"step size {h:.3g} s fell below dt_min = {opt.dt_min:.3g} s "
                                    f"at t = {st.t:.6g} s")
            for jacobian in ladder:      # a Newton failure: a fresher Jacobian, then full Newton
                ok, its, reason, u_pred = self._solve(order, h, jacobian)
                if ok or not reason.startswith("Newton"):
                    break
            if not ok:
                st.rejected += 1
                if reason.startswith("Newton"):
                    st.newton_failures += 1
                if opt.fixed:
                    raise StepSizeError(f"fixed step dt = {h:.3g} s failed at t = {st.t:.6g} s: "
                                        f"{reason}")
                if order > 1 and not reason.startswith("Newton"):
                    order = 1            # unphysical result: backward Euler keeps chi > 0, a down
                    continue
                self._set_h(h * opt.shrink_newton)
                landing_from = None
                if st.h < opt.dt_min:
                    raise StepSizeError(f"step size fell below dt_min = {opt.dt_min:.3g} s at "
                                        f"t = {st.t:.6g} s; last failure: {reason}")
                continue
            u_new = self.problem.trial_state()
            d = u_new - u_pred
            safety = opt.safety * (2 * NEWTON_MAX_IT + 1) / (2 * NEWTON_MAX_IT + its)
            scale = opt.rtol * np.maximum(self.problem.magnitude(st.D[0]),
                                          self.problem.magnitude(u_new))
            err = 0.0 if opt.fixed else self._norm(self._error_const[order] * d, scale)
            if err > 1.0:
                st.rejected += 1
                self._set_h(h * max(opt.shrink_min, opt.safety_rejected * safety
                                    * err ** (-1.0 / (order + 1))))
                landing_from = None
                continue
            break
        self.problem.accept(h)
        landed = h == remaining
        st.t = t_stop if landed else st.t + h
        st.steps += 1
        self._update_differences(order, d)
        if opt.fixed:
            self._raise_order_fixed()
        else:
            self._choose_order_and_step(order, err, scale, safety)
        if landed and landing_from is not None and landing_from > st.h:
            self._set_h(min(landing_from, opt.growth_max * st.h))
        return StepInfo(t=st.t, dt=h, newton_its=its, milestone=t_stop if landed else None,
                        step=st.steps)

    def _update_differences(self, order: int, d):
        """D after an accepted step of order `order` whose Newton correction was d."""
        st = self.state
        D = st.D
        if order != st.order:        # a step retried at order 1
            st.order, st.n_equal_steps = order, 0
        D[order + 2] = d - D[order + 1]
        D[order + 1] = d
        for i in reversed(range(order + 1)):
            D[i] += D[i + 1]
        st.n_equal_steps += 1

    def _raise_order_fixed(self):
        st = self.state
        if st.n_equal_steps >= st.order + 1 and st.order < self.options.max_order:
            st.order += 1
            st.n_equal_steps = 0

    def _choose_order_and_step(self, order, err, scale, safety):
        """After order + 1 equal steps: the order among order-1, order, order+1 and the step
        that the error estimates of each allow (Shampine & Reichelt; SciPy's BDF)."""
        st, opt = self.state, self.options
        if st.n_equal_steps < order + 1:
            return
        D = st.D
        err_m = self._norm(self._error_const[order - 1] * D[order], scale) if order > 1 else math.inf
        err_p = self._norm(self._error_const[order + 1] * D[order + 2], scale) \
            if order < opt.max_order else math.inf
        with np.errstate(divide="ignore"):
            factors = np.array([err_m, err, err_p]) ** (-1.0 / np.arange(order, order + 3))
        st.order = order + int(np.argmax(factors)) - 1
        factor = min(opt.growth_max, safety * float(np.max(factors)))
        self._set_h(st.h * factor)

    def run(self, t_end: float, milestones=(), on_step=None):
        """Step to t_end, landing exactly on each milestone time; call on_step(StepInfo)."""
        stops = sorted(m for m in set(milestones) if self.state.t < m < t_end) + [t_end]
        for t_stop in stops:
            while self.state.t < t_stop:
                info = self.advance(t_stop)
                if on_step is not None:
                    on_step(info)
