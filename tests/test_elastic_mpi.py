"""The same elastic-layer run (unstructured triangles, seeded random perturbation, the band
starting to form) on 1 and 2 ranks: series and mid-line profiles agree to 1e-8 relative, with
LU (PETSc's on one rank, MUMPS on two) and with the Krylov solver.  Fixed BDF2 steps with
Newton to newton_rtol, as in tests/test_layer_mpi.py."""
import textwrap

import numpy as np
import pytest

from conftest import mpirun_npz

SCRIPT = textwrap.dedent('''
    import dataclasses
    import sys
    import numpy as np
    from mpi4py import MPI
    from fem_gouge import scenario
    from fem_gouge.elastic import ElasticLayerProblem
    from fem_gouge.runner import simulate

    out, solver = sys.argv[1], sys.argv[2]
    scn = dataclasses.replace(scenario.load("layer-2d"), kind="elastic-layer").with_options(
        W=0.3, nx=0, h_min=2.5e-2, h_max=8e-2, end_strain=0.14, linear_solver=solver,
        fixed_dt=True, integrator="bdf2", dt_initial_strain=1e-3,
        perturbation="random", amplitude=0.3, correlation_length=0.1, seed=3)
    prob = ElasticLayerProblem(scn, comm=MPI.COMM_WORLD)
    series, _ = simulate(scn, prob)
    prof = prob.profile()
    vals = np.array([series[k] for k in prob.series_columns])
    allv = MPI.COMM_WORLD.allgather(vals)
    assert all(np.array_equal(allv[0], v) for v in allv)        # same values on every rank
    if MPI.COMM_WORLD.rank == 0:
        np.savez(out, t=series["time"], **{k: series[k] for k in prob.series_columns},
                 **{"profile_" + k: v for k, v in prof.items()})
''')


def run(n, tmp_path, solver):
    return mpirun_npz(n, tmp_path, SCRIPT, "elastic_run", solver)


@pytest.mark.mpi
@pytest.mark.parametrize("solver", ["lu", "krylov"])
def test_two_ranks_agree_with_one(tmp_path, solver):
    serial, par = run(1, tmp_path, solver), run(2, tmp_path, solver)
    assert len(serial["t"]) == len(par["t"])
    assert serial["gdot_pl_center"][-1] > serial["mean_gdot_pl"][-1] > 0    # localising
    for key in ("stress", "chi_center", "a_center", "gdot_pl_center", "a_edge", "mean_gdot_pl",
                "band_width", "plastic_work", "fracture_energy", "elastic_energy",
                "boundary_work"):
        ref = np.abs(serial[key]).max()
        assert np.abs(par[key] - serial[key]).max() <= 1e-8 * ref, key
    for key in ("y", "chi", "a", "gdot_pl", "plastic_strain", "tau_norm"):
        s, p = serial["profile_" + key], par["profile_" + key]
        assert np.abs(p - s).max() <= 1e-8 * np.abs(s).max(), key
