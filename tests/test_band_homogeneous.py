"""chip = 0: the band solution stays spatially uniform and equals the 0-D homogeneous solution
(fem_gouge.point.PointProblem) under the same fixed-step stepper, through the stress peak."""
import numpy as np
import pytest
from mpi4py import MPI

from fem_gouge import scenario
from fem_gouge.band import BandProblem
from fem_gouge.stepping import AdaptiveStepper

point = pytest.importorskip("fem_gouge.point", reason="fem_gouge/point.py (PointProblem) missing")


# the transient closure with a smooth yield (tanh T, thermal noise: docs/model.md), so that
# the fixed steps take its peak as they take the quasi-stationary one
TRANSIENT = dict(closure="transient", T_law="tanh", rho=1e-4)


@pytest.mark.parametrize("integrator,kappa0,closure", [
    ("euler", 0.1, {}), ("bdf2", 0.1, {}), ("bdf2", 0.0, {}), ("bdf2", 0.1, TRANSIENT)])
def test_uniform_band_equals_point_problem(integrator, kappa0, closure):
    scn = scenario.load("disorder-limited").with_options(
        chip=0.0, kappa0=kappa0, integrator=integrator, fixed_dt=True, dt_initial_strain=1e-4,
        end_strain=0.185, h_min=0.05, h_max=0.2, **closure)
    band = BandProblem(scn, comm=MPI.COMM_WORLD)
    pt = point.PointProblem(scn)
    sb = AdaptiveStepper(band, scn.stepper_options())
    sp = AdaptiveStepper(pt, scn.stepper_options())
    t_end = scn.loading.end_strain / scn.loading.gdot
    peak = 0.0
    worst = 0.0
    while sb.state.t < t_end:
        sb.advance(t_end)
        sp.advance(t_end)
        assert sb.state.t == pytest.approx(sp.state.t, rel=1e-14)
        row, ref = band.series_row(), pt.series_row()
        prof = band.profile()
        # spatially uniform
        assert np.ptp(prof["chi"]) <= 1e-12 * prof["chi"].max()
        assert np.ptp(prof["a"]) <= 1e-12 * prof["a"].max()
        for key, rkey in (("stress", "stress"), ("chi_center", "chi"), ("a_center", "a"),
                          ("mean_gdot_pl", "gdot_pl"), ("plastic_work", "plastic_work")):
            scale = max(abs(ref[rkey]), 1e-300)
            worst = max(worst, abs(row[key] - ref[rkey]) / scale if ref[rkey] else abs(row[key]))
        peak = max(peak, row["stress"])
    assert peak > scn.params.s0 and row["stress"] < peak        # went through the peak
    assert worst < 1e-8, worst
