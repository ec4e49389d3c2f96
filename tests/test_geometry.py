"""Runs at a non-default geometry: half-width L != 1 m and a 2-D layer with W != 0.5 m.

Every scenario of the paper uses L = 1 m, so a law that multiplies by L where it should divide
(eq:x_init's sech(k y / L) written sech(k y L), the mean (1/2L) int gdot_pl dy of eq:sdot2 taken
as (1/2) int) is invisible at the defaults (issue 15, item 6).  Here:

* the initial compactivity at the nodes is eq:x_init written out in the test, at L = 0.25 m and
  L = 3 m;
* the disorder-limited band at L = 0.25 m (mesh sizes and fine zone scaled with L, k kept)
  equals the one at L = 1 m in y/L: in the equations L enters only through eq:x_init and the
  mean of eq:sdot2, and the diffusion length D0^(1/2) a ~ 1e-4 m is negligible against both
  half-widths, so stress, centre values, energies per unit volume and the band and comminuted
  widths divided by L must agree (measured: within 5e-5 relative; tolerance 2e-4);
* a uniform band (chip = 0) at L = 0.25 m equals the 0-D ODE solved by SciPy
  (fem_gouge.verification.reference.solve_homogeneous): an absolute check of the mean at L != 1;
* a 2-D layer at W = 0.2 m, L = 0.25 m without perturbation reproduces that band, and its
  initial chi with a cosine perturbation is eq:x_init times 1 + amplitude cos(k_x (x - W/2)).

Fixed BDF2 steps (Newton to 1e-10) so that the compared runs take the same steps.
"""
import dataclasses
import math

import numpy as np
import pytest
from mpi4py import MPI

from fem_gouge import compat, scenario
from fem_gouge.band import BandProblem
from fem_gouge.runner import simulate
from fem_gouge.verification.reference import solve_homogeneous

END = 0.3                 # past the stress peak (~0.16) and the grain-splitting burst
FIXED = dict(fixed_dt=True, integrator="bdf2", dt_initial_strain=2.5e-4)
SCALE_RTOL = 2e-4         # L = 1 against L = 0.25 in y/L (measured <= 5e-5)


def at_L(L, name="disorder-limited", **kw):
    """The built-in band with the half-width L and its [mesh] sizes scaled by L (k kept)."""
    base = scenario.load(name)
    m = base.mesh
    opts = dict(L=L, h_min=m.h_min * L, h_max=m.h_max * L, fine_width=m.fine_width * L,
                end_strain=END, profiles=(), output_strains=(), plots=False)
    opts.update(kw)
    return base.with_options(**opts)


def run(scn):
    prob = BandProblem(scn, comm=MPI.COMM_WORLD)
    series, _ = simulate(scn, prob)
    return series, prob


def sech_profile(ini, y, L):
    """eq:x_init: chi(y, 0) = chibar + chip sech(k y / L)."""
    return np.array([ini.chibar + ini.chip / math.cosh(ini.k * yi / L) for yi in y])


@pytest.mark.parametrize("L", [0.25, 3.0])
def test_initial_chi_is_eq_x_init_at_the_nodes(L):
    scn = at_L(L)
    p = BandProblem(scn, comm=MPI.COMM_WORLD).profile()
    y = p["y"]
    assert y[0] == pytest.approx(-L, rel=1e-12) and y[-1] == pytest.approx(L, rel=1e-12)
    want = sech_profile(scn.initial, y, L)
    np.testing.assert_allclose(p["chi"], want, rtol=1e-14, atol=0)
    # the perturbation spreads over L/k: half its amplitude at |y| = acosh(2) L / k
    ini = scenario.load("disorder-limited").initial
    assert ini.chip > 0 and scn.initial.k == ini.k
    np.testing.assert_array_equal(p["a"], scn.params.a0)


@pytest.fixture(scope="module")
def bands():
    return {L: run(at_L(L, **FIXED)) for L in (1.0, 0.25)}


SCALED = {"band_width": 1, "comminuted_width": 1}      # lengths: compare as width / L
SAME = ("stress", "a_center", "a_edge", "chi_center", "mean_gdot_pl", "gdot_pl_center",
        "plastic_work", "fracture_energy", "compaction_work", "heat")


def test_band_at_quarter_metre_is_the_metre_band_in_y_over_L(bands):
    (s1, p1), (sq, pq) = bands[1.0], bands[0.25]
    assert len(s1["strain"]) == len(sq["strain"])
    np.testing.assert_allclose(sq["strain"], s1["strain"], rtol=1e-12)
    np.testing.assert_allclose(pq.profile()["y"], 0.25 * p1.profile()["y"], rtol=1e-12, atol=1e-15)
    for key in SAME + tuple(SCALED):
        ref = s1[key]
        got = sq[key] / 0.25 if key in SCALED else sq[key]
        err = np.max(np.abs(got - ref)) / np.max(np.abs(ref))
        assert err <= SCALE_RTOL, (key, err)
    # the run is the paper's disorder-limited band, not a trivial one: past the peak, grains
    # comminuted to a few micrometres in a band of ~10-20 % of the width, untouched at the edges
    P = at_L(0.25).params
    assert sq["stress"].max() > P.s0 and sq["stress"][-1] < 0.99 * sq["stress"].max()
    assert 1e-6 < sq["a_center"][-1] < 1e-5 and sq["a_edge"][-1] > 0.9 * P.a0
    assert 0.05 < sq["band_width"][-1] / (2 * 0.25) < 0.3
    assert 0.05 < sq["comminuted_width"][-1] / (2 * 0.25) < 0.3
    assert all(np.all(np.isfinite(sq[k])) for k in SAME + tuple(SCALED))


def test_uniform_band_at_quarter_metre_equals_the_0d_ode():
    # adaptive steps at rtol 1e-6: the homogeneous grain-splitting burst at strain 0.177 is so
    # abrupt that fixed steps of 2.5e-4 miss chi there by 40 % (measured at rtol 1e-6: stress
    # 6e-5, a and chi 5e-4)
    scn = at_L(0.25, chip=0.0, rtol=1e-6)
    series, prob = run(scn)
    ode = solve_homogeneous(scn, rtol=1e-11, atol=1e-14, strains=series["strain"])
    assert np.ptp(prob.profile()["chi"]) <= 1e-12 * prob.profile()["chi"].max()
    s_err = np.max(np.abs(series["stress"] - ode.stress)) / np.max(ode.stress)
    a_err = np.max(np.abs(series["a_center"] / ode.a - 1))
    chi_err = np.max(np.abs(series["chi_center"] / ode.chi - 1))
    assert s_err < 3e-4 and a_err < 2e-3 and chi_err < 2e-3, (s_err, a_err, chi_err)
    assert np.max(ode.stress) > scn.params.s0 and ode.a[-1] < 0.5 * scn.params.a0


def test_layer_at_W_fifth_L_quarter_reproduces_the_band(bands):
    sq, pq = bands[0.25]
    scn = at_L(0.25, **FIXED)
    layer = dataclasses.replace(scn, kind="layer").with_options(W=0.2, nx=2,
                                                                cell_type="quadrilateral")
    sl, pl = run(layer)
    assert len(sl["strain"]) == len(sq["strain"])
    for key in SAME + tuple(SCALED):
        err = np.max(np.abs(sl[key] - sq[key])) / np.max(np.abs(sq[key]))
        assert err <= 1e-8, (key, err)          # measured <= 1e-12


def test_layer_initial_chi_with_cosine_perturbation_at_W_fifth():
    W, L, amp = 0.2, 0.25, 0.5
    kx = 2 * math.pi / W
    scn = dataclasses.replace(at_L(L), kind="layer").with_options(
        W=W, nx=4, cell_type="quadrilateral", perturbation="cosine", amplitude=amp, wavenumber=kx)
    prob = BandProblem(scn, comm=MPI.COMM_WORLD)
    xy = compat.dof_coordinates(prob.forms.V)
    chi = compat.values(prob.forms.u)[0::prob.bs]
    ini = scn.initial
    n = chi.size
    want = np.array([ini.chibar + ini.chip / math.cosh(ini.k * y / L)
                     * (1.0 + amp * math.cos(kx * (x - W / 2))) for x, y in xy[:n, :2]])
    np.testing.assert_allclose(chi, want, rtol=1e-14, atol=0)
    assert np.max(xy[:, 0]) == pytest.approx(W) and np.max(xy[:, 1]) == pytest.approx(L)
