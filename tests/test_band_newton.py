"""The band's simplified Newton (fem_gouge.solver with the stepper's NewtonTest): the Jacobian is
kept over many steps, PETSc factors the matrix only when it changes, and a run with a fresh
Jacobian at every iteration (fixed steps, full Newton) agrees with it to the time tolerance."""
import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from fem_gouge import scenario
from fem_gouge.band import BandProblem
from fem_gouge.runner import simulate


def _run(**options):
    scn = scenario.load("disorder-limited").with_options(
        end_strain=0.2, profiles=(), output_strains=(), plots=False, **options)
    prob = BandProblem(scn, comm=MPI.COMM_WORLD)
    series, stepper = simulate(scn, prob)
    return series, stepper, prob


def test_jacobian_is_kept_and_factored_only_when_the_matrix_changes():
    PETSc.Log.begin()
    lu = PETSc.Log.Event("MatLUFactorNum")
    before = lu.getPerfInfo()["count"]
    series, stepper, prob = _run()
    factorisations = lu.getPerfInfo()["count"] - before
    st, stats = stepper.state, prob.stats()
    assert series["stress"].max() > 15e6 and series["a_center"][-1] < 0.2 * series["a_center"][0]
    assert factorisations == stats["matrix_updates"]
    assert stats["jacobian_evaluations"] < 0.15 * st.newton_its    # kept over many iterations
    assert stats["matrix_updates"] < 0.3 * st.newton_its           # refactored on h changes only


def test_kept_jacobian_run_agrees_with_full_newton_fixed_steps():
    adaptive, _, _ = _run()
    fixed, _, _ = _run(integrator="bdf2", fixed_dt=True, dt_initial_strain=2e-5)
    s_fixed = np.interp(adaptive["strain"], fixed["strain"], fixed["stress"])
    assert np.max(np.abs(adaptive["stress"] - s_fixed)) < 2e-3 * fixed["stress"].max()


def test_residual_after_a_run_is_assembled_again():
    """The NewtonTest's verdict belongs to one solve: du/dt at the state a run ended on (what a
    new stepper on the same problem starts from) is the real rate, not a skipped residual."""
    _, _, prob = _run()
    rate = prob.rate()
    mean = prob.series_row()["mean_gdot_pl"]
    assert np.all(np.isfinite(rate)) and np.abs(rate[:-1]).max() > 0
    assert rate[-1] == pytest.approx(prob.P.G * (prob.scn.loading.gdot - mean), rel=1e-10)
