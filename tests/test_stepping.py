"""The time stepper alone (fem_gouge.stepping) on a smooth ODE with a known solution,
du/dt = -u^2, u(0) = 1, u = 1/(1 + t): global error against rtol, the order it reaches, the
rescaling of the difference array, and the Newton convergence test."""
import dataclasses
import math

import numpy as np
import pytest

from fem_gouge import parallel
from fem_gouge.scenario import SolverOptions
from fem_gouge.stepping import AdaptiveStepper, NewtonTest, StepSizeError, change_D


def options(method, rtol, dt_initial=1e-4, **solver):
    """The stepper's options as a scenario builds them (t in units of the strain: gdot = 1)."""
    return SolverOptions(integrator=method, rtol=rtol, dt_initial_strain=dt_initial,
                         dt_max_strain=1.0, **solver).stepper_options(1.0)


class Riccati:
    """du/dt = -u^2 in the stepping protocol, Newton with the exact Jacobian."""

    comm = parallel.SELF

    def __init__(self):
        self.u = np.array([1.0])
        self.max_order_seen = 0

    def state(self):
        return self.u.copy()

    def rate(self):
        return -self.u ** 2

    def magnitude(self, u):
        return np.abs(u)

    def try_step(self, t, h, base=None, guess=None, newton=None, jacobian="every"):
        base = self.u if base is None else base
        u = (self.u if guess is None else guess).copy()
        verdict, k = newton.CONTINUE, 0
        while verdict == newton.CONTINUE:
            k += 1
            du = -(u - base + h * u ** 2) / (1.0 + 2.0 * h * u)
            u = u + du
            verdict = newton.check(k, du)
        if verdict == newton.DIVERGED:
            return False, k, "Newton did not converge"
        self._trial = u
        return True, k, ""

    def trial_state(self):
        return self._trial

    def accept(self, dt):
        self.u = self._trial


def solve(method, rtol, t_end=20.0):
    prob = Riccati()
    stepper = AdaptiveStepper(prob, options(method, rtol))
    orders = set()
    stepper.run(t_end, on_step=lambda info: orders.add(stepper.state.order))
    error = abs(prob.u[0] * (1.0 + t_end) - 1.0)
    return error, stepper.state.steps, max(orders)


@pytest.mark.parametrize("method, order", [("ndf", 5), ("bdf", 5), ("bdf2", 2), ("euler", 1)])
def test_global_error_follows_rtol(method, order):
    """Controlling the error per step at order p, the global error goes like rtol^(p/(p+1))."""
    e1, _, _ = solve(method, 1e-5)
    e2, _, _ = solve(method, 1e-7)
    expected = 1e-2 ** (order / (order + 1.0))
    assert 0.4 * expected < e2 / e1 < 2.5 * expected
    assert e2 < 30 * 1e-7 ** (order / (order + 1.0))


def test_variable_order_reaches_order_five_and_saves_steps():
    _, n_bdf_loose, order = solve("bdf", 1e-6)
    _, n_bdf_tight, _ = solve("bdf", 1e-9)
    _, n_bdf2_loose, order2 = solve("bdf2", 1e-6)
    _, n_bdf2_tight, _ = solve("bdf2", 1e-9)
    assert order == 5 and order2 == 2
    # steps grow like rtol^(-1/(k+1)): 1e3^(1/6) = 3.2 at order 5, 1e3^(1/3) = 10 at order 2
    assert n_bdf_tight / n_bdf_loose < 5.0
    assert n_bdf2_tight / n_bdf2_loose > 7.0
    assert n_bdf_tight < n_bdf2_tight / 5


@pytest.mark.parametrize("order", [1, 3, 5])
def test_change_D_keeps_the_interpolating_polynomial(order):
    """Differences of a polynomial of degree `order` sampled at step h, rescaled to step q h,
    predict the polynomial exactly at the next point of the new grid."""
    p = np.polynomial.Polynomial(np.arange(1.0, order + 2.0))
    h, q, t0 = 0.1, 0.37, 1.0
    values = p(t0 - h * np.arange(order + 1))           # u_n, u_{n-1}, ...
    D = np.zeros((8, 1))
    diffs = values.copy()
    for j in range(order + 1):                          # D[j] = j-th backward difference
        D[j, 0] = diffs[0]
        diffs = diffs[:-1] - diffs[1:]
    assert D[:order + 1, 0].sum() == pytest.approx(p(t0 + h), rel=1e-12)
    change_D(D, order, q)
    assert D[:order + 1, 0].sum() == pytest.approx(p(t0 + q * h), rel=1e-12)


def test_newton_test_converges_diverges_and_gives_up_early():
    norm = lambda dy: float(np.max(np.abs(dy)))
    t = NewtonTest(norm, tol=1e-2, max_it=4)
    assert t.check(1, np.array([0.0])) == t.CONVERGED                 # exact predictor
    t = NewtonTest(norm, tol=1e-2, max_it=4)
    assert t.check(1, np.array([1.0])) == t.CONTINUE
    assert t.check(2, np.array([1e-3])) == t.CONVERGED               # rate 1e-3
    t = NewtonTest(norm, tol=1e-2, max_it=4)
    t.check(1, np.array([1.0]))
    assert t.check(2, np.array([3.0])) == t.DIVERGED                 # growing
    t = NewtonTest(norm, tol=1e-2, max_it=4)
    t.check(1, np.array([1.0]))
    assert t.check(2, np.array([0.5])) == t.DIVERGED                 # 0.5^2 * 0.5 > tol
    t = NewtonTest(norm, tol=1e-2, max_it=30, patient=True)
    t.check(1, np.array([1.0]))
    assert t.check(2, np.array([1.5])) == t.CONTINUE                 # patient: only max_it


def test_step_floor_is_a_clear_error():
    prob = Riccati()
    opts = dataclasses.replace(options("ndf", 1e-6, dt_initial=1e-3, dt_min=1e-6), rtol=1e-30)
    stepper = AdaptiveStepper(prob, opts)
    with pytest.raises(StepSizeError, match="dt_min"):
        stepper.run(1.0)
    assert math.isfinite(prob.u[0])


def test_newton_tolerance_per_method():
    """SciPy's tolerance for backward Euler and BDF2; 5x (capped at CVODE's 0.1) for the
    variable-order methods, whose work-precision study it shortens (benchmarks/README.md)."""
    eps = np.finfo(float).eps
    for method, factor, cap in (("euler", 1, 0.03), ("bdf2", 1, 0.03), ("bdf", 5, 0.1),
                                ("ndf", 5, 0.1)):
        for rtol in (1e-2, 2e-4, 1e-6, 1e-15):
            expected = max(10 * eps / rtol, min(cap, factor * math.sqrt(rtol)))
            opts = dataclasses.replace(options(method, 1e-6), rtol=rtol)
            assert opts.newton_tol == pytest.approx(expected)
    assert options("ndf", 1e-6, fixed_dt=True).newton_tol == 1.0

