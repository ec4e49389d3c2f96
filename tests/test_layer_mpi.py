"""The same 2-D layer run (unstructured triangles, seeded random perturbation) on 1 and 2 ranks:
the initial state node by node (the random field is rank-count independent, to rounding), the
series, the mid-line profiles and the stress history agree to 1e-8 relative.  Fixed BDF2 steps
with Newton to newton_rtol: an adaptive run's simplified Newton stops at 7 % of the local error
tolerance, where the partitions' different LU round-off can flip an accept or order decision,
after which the two runs agree only to the time tolerance."""
import textwrap

import numpy as np
import pytest

from conftest import mpirun_npz

SCRIPT = textwrap.dedent('''
    import sys
    import numpy as np
    from mpi4py import MPI
    from fem_gouge import compat, scenario
    from fem_gouge.band import BandProblem
    from fem_gouge.runner import simulate

    out, solver = sys.argv[1], sys.argv[2]
    scn = scenario.load("layer-2d").with_options(
        W=0.3, nx=0, h_min=2.5e-2, h_max=8e-2, end_strain=0.17, linear_solver=solver,
        fixed_dt=True, integrator="bdf2", dt_initial_strain=2.5e-4,
        perturbation="random", amplitude=0.3, correlation_length=0.1, seed=3)
    prob = BandProblem(scn, comm=MPI.COMM_WORLD)
    n = compat.owned_nodes(prob.forms.V)
    xy = compat.dof_coordinates(prob.forms.V)[:n, :2]
    chi0 = compat.values(prob.forms.u)[0:n * prob.bs:prob.bs]
    init = np.vstack(MPI.COMM_WORLD.allgather(np.column_stack([xy, chi0])))
    series, _ = simulate(scn, prob)
    prof = prob.profile()
    vals = np.array([series[k] for k in prob.series_columns])
    allv = MPI.COMM_WORLD.allgather(vals)
    assert all(np.array_equal(allv[0], v) for v in allv)        # same values on every rank
    if MPI.COMM_WORLD.rank == 0:
        np.savez(out, t=series["time"], init=init[np.lexsort(init[:, :2].T)],
                 **{k: series[k] for k in prob.series_columns},
                 **{"profile_" + k: v for k, v in prof.items()})
''')


def run(n, tmp_path, solver):
    return mpirun_npz(n, tmp_path, SCRIPT, "layer_run", solver)


@pytest.mark.mpi
@pytest.mark.parametrize("solver", ["lu", "krylov"])
def test_two_ranks_agree_with_one(tmp_path, solver):
    serial, par = run(1, tmp_path, solver), run(2, tmp_path, solver)
    # the node coordinates themselves differ by an ulp between partitions (dolfinx tabulates
    # them per cell), so the random field agrees to rounding, not bitwise
    np.testing.assert_allclose(par["init"], serial["init"], rtol=1e-13, atol=1e-15)
    assert np.ptp(serial["init"][np.abs(serial["init"][:, 1]) < 1e-12, 2]) > 1e-3  # perturbed
    assert len(serial["t"]) == len(par["t"])
    np.testing.assert_allclose(par["t"], serial["t"], rtol=1e-10)
    assert serial["stress"].max() > 15e6
    for key in ("stress", "chi_center", "a_center", "gdot_pl_center", "a_edge", "mean_gdot_pl",
                "band_width", "comminuted_width", "plastic_work", "fracture_energy"):
        ref = np.abs(serial[key]).max()
        assert np.abs(par[key] - serial[key]).max() <= 1e-8 * ref, key
    for key in ("y", "chi", "a", "gdot_pl", "plastic_strain"):
        s, p = serial["profile_" + key], par["profile_" + key]
        assert np.abs(p - s).max() <= 1e-8 * np.abs(s).max(), key
