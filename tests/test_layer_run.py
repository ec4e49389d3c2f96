"""Short 2-D layer runs: an x-independent initial state reproduces the 1-D band (series and
profiles; to rounding on structured quadrilaterals, to the quadrature of the diffusion term on
triangles), and the Krylov solver reproduces the LU runs."""
import dataclasses

import numpy as np
import pytest
from mpi4py import MPI

from fem_gouge import compat, energy, scenario
from fem_gouge.band import BandProblem
from fem_gouge.band_outputs import SERIES_COLUMNS
from fem_gouge.runner import simulate

END = 0.17      # just past the stress peak: the band has formed


def coarse(kind="band", **kw):
    scn = scenario.load("disorder-limited").with_options(h_min=1e-2, h_max=5e-2, rtol=1e-4,
                                                         end_strain=END)
    return dataclasses.replace(scn, kind=kind).with_options(**kw)


def run(scn):
    prob = BandProblem(scn, comm=MPI.COMM_WORLD)
    series, _ = simulate(scn, prob)
    series["t"] = series["time"]
    return series, prob.profile(), prob


# The x-independence comparison uses fixed steps with Newton converged to 1e-10: adaptive runs
# take the same steps only while every accept/reject and every simplified-Newton stopping
# decision falls the same way, which round-off differences between the two meshes can change.
FIXED = dict(fixed_dt=True, integrator="bdf2", dt_initial_strain=2.5e-4)


@pytest.fixture(scope="module")
def band():
    return run(coarse(**FIXED))


def assert_series_close(a, b, rtol):
    assert len(a["t"]) == len(b["t"])
    for key in ("t",) + SERIES_COLUMNS:
        # the residual and the diffusion work are small differences of the energies
        of = "plastic_work" if key in (energy.DIFFUSION, energy.RESIDUAL) else key
        ref = max(np.abs(a[of]).max(), 1e-300)
        err = np.abs(a[key] - b[key]).max()
        assert err <= rtol * ref, (key, err / ref)


def assert_profiles_close(a, b, rtol):
    np.testing.assert_allclose(b["y"], a["y"], atol=1e-13)
    for key in ("chi", "a", "gdot_pl", "plastic_strain", "Lambda"):
        err = np.abs(a[key] - b[key]).max()
        assert err <= rtol * np.abs(a[key]).max(), (key, err)


@pytest.mark.parametrize("cell_type,rtol", [("quadrilateral", 1e-9), ("triangle", 1e-6)])
def test_x_independent_layer_reproduces_the_band(band, cell_type, rtol):
    s1, p1, _ = band
    assert s1["stress"].max() > 15e6 and s1["a_center"][-1] < 0.5 * s1["a_center"][0]
    s2, p2, prob = run(coarse("layer", W=0.1, nx=2, cell_type=cell_type, **FIXED))
    assert_series_close(s1, s2, rtol)
    assert_profiles_close(p1, p2, rtol)
    # and the 2-D nodal state itself is x-independent
    xy = compat.dof_coordinates(prob.forms.V)
    chi = compat.values(prob.forms.u)[0::prob.bs]
    y = np.round(xy[:, 1], 12)
    spread = max(np.ptp(chi[y == v]) for v in np.unique(y))
    assert spread <= rtol * chi.max()


def test_krylov_reproduces_lu_on_a_perturbed_layer():
    # fixed steps with Newton to 1e-10, as above: an adaptive run's simplified Newton stops at a
    # fraction of the local error tolerance, and the two linear solvers' different rounding
    # then reaches the series (1.2e-7 in the comminuted width, measured)
    kw = dict(W=0.2, nx=6, cell_type="triangle", perturbation="cosine", amplitude=0.5,
              wavenumber=2 * np.pi / 0.2, **FIXED)
    s_lu, p_lu, prob_lu = run(coarse("layer", **kw))
    s_kr, p_kr, prob_kr = run(coarse("layer", linear_solver="krylov", **kw))
    assert_series_close(s_lu, s_kr, 1e-7)
    assert_profiles_close(p_lu, p_kr, 1e-7)
    st = prob_kr.stats()
    assert st["snes_iterations"] == prob_lu.stats()["snes_iterations"]
    assert st["linear_solves"] > st["snes_iterations"]            # Krylov iterations counted


def test_perturbation_makes_the_layer_x_dependent():
    s, p, prob = run(coarse("layer", W=0.2, nx=6, perturbation="cosine", amplitude=0.5,
                            wavenumber=2 * np.pi / 0.2))
    xy = compat.dof_coordinates(prob.forms.V)
    chi = compat.values(prob.forms.u)[0::prob.bs]
    centre = np.abs(xy[:, 1]) < 1e-12
    lo = MPI.COMM_WORLD.allreduce(float(chi[centre].min(initial=np.inf)), op=MPI.MIN)
    hi = MPI.COMM_WORLD.allreduce(float(chi[centre].max(initial=0.0)), op=MPI.MAX)
    assert hi - lo > 1e-3                     # the band is stronger where the sech term is
