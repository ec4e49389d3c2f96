"""The finite-volume reference solver (fem_gouge.verification.reference): Jacobian, homogeneous limit,
spatial convergence, symmetry, helpers.  Fast: the whole file runs in well under a minute."""
import json

import numpy as np
import pytest

from fem_gouge import laws, scenario
from fem_gouge.verification import reference as R


def random_state(S: R.BandSystem, s_scaled: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = S.initial_state()
    n = S.n
    u[:n] = 0.06 + 0.03 * rng.random(n)
    if S.with_a:
        u[n:2 * n] = 0.05 + 0.95 * rng.random(n)
    u[-1] = s_scaled
    return u


def fd_jacobian(S: R.BandSystem, u: np.ndarray) -> np.ndarray:
    J = np.empty((u.size, u.size))
    for k in range(u.size):
        h = 1e-6 * max(abs(u[k]), 1e-2)
        up, um = u.copy(), u.copy()
        up[k] += h
        um[k] -= h
        J[:, k] = (S.rhs(0.0, up) - S.rhs(0.0, um)) / (2 * h)
    return J


@pytest.mark.parametrize("name", ["disorder-limited", "diffusion-limited"])
@pytest.mark.parametrize("kappa0", [0.1, 0.0])
@pytest.mark.parametrize("face_mean", ["harmonic", "arithmetic"])
@pytest.mark.parametrize("n_cells", [9, 10])
def test_jacobian_matches_finite_differences(name, kappa0, face_mean, n_cells):
    # D0 large so that the diffusion stencil carries a large part of every row
    scn = scenario.load(name).with_options(kappa0=kappa0, D0=1e10)
    S = R.BandSystem(scn, R.make_grid(1.0, n_cells, 3.0), face_mean)
    for s_scaled in (1.3, 0.7):          # flowing, and below the yield stress (gdot_pl = 0)
        u = random_state(S, s_scaled)
        J = S.jac(0.0, u)
        Jd = J.toarray()
        Jfd = fd_jacobian(S, u)
        scale = np.abs(Jfd).max(axis=1, keepdims=True) + 1e-300
        assert np.max(np.abs(Jd - Jfd) / scale) < 1e-6
        # the diffusion part is really tested: it is a sizeable part of the chi-chi block
        S0 = R.BandSystem(scn.with_options(D0=0.0), S.grid, face_mean)
        if s_scaled > 1:
            diff = np.abs(Jd - S0.jac(0.0, u).toarray())[:S.n, :S.n]
            assert diff.max() > 0.1 * np.abs(Jd[:S.n, :S.n]).max()
        # nothing outside the declared sparsity pattern
        pattern = S.sparsity().toarray() != 0
        assert np.all(Jd[~pattern] == 0)
        assert J.shape == (S.size, S.size)


def test_jacobian_in_solve_ivp_fd_mode_agrees():
    scn = scenario.load("diffusion-limited")
    kw = dict(n_cells=40, rtol=1e-8, atol=1e-10, end_strain=0.3, strains=np.linspace(0, 0.3, 31))
    a = R.solve_reference(scn, jac="analytic", **kw)
    b = R.solve_reference(scn, jac="fd", **kw)
    assert np.max(np.abs(a.stress - b.stress)) / np.max(a.stress) < 1e-5
    assert abs(a.a_center[-1] / b.a_center[-1] - 1) < 1e-4


@pytest.mark.parametrize("name", ["disorder-limited", "diffusion-limited"])
def test_homogeneous_limit(name):
    scn = scenario.load(name).with_options(chip=0.0)
    strains = np.linspace(0.0, 0.5, 101)
    fv = R.solve_reference(scn, n_cells=12, rtol=1e-10, atol=1e-13, strains=strains,
                           profile_strains=(0.2, 0.5))
    ode = R.solve_homogeneous(scn, rtol=1e-11, atol=1e-14, strains=strains)
    assert fv.success
    # spatially uniform to round-off (exactly 0 with SciPy 1.10; an ulp or two with 1.15)
    for p in fv.profiles.values():
        for v in (p["chi"], p["a"]):
            assert np.ptp(v) <= 4 * np.spacing(np.max(np.abs(v)))
    assert np.max(np.abs(fv.stress - ode.stress)) / np.max(ode.stress) < 1e-6
    assert np.max(np.abs(fv.chi_center - ode.chi)) / np.max(ode.chi) < 1e-6
    assert np.max(np.abs(fv.a_center / ode.a - 1)) < 1e-6
    # the run is not trivial: the stress passed the yield stress and the grains broke
    assert np.max(ode.stress) > scn.params.s0 and ode.a[-1] < 0.5 * scn.params.a0


def test_elastic_loading_and_disorder_limited_band():
    scn = scenario.load("disorder-limited")
    r = R.solve_reference(scn, n_cells=100, rtol=1e-6, atol=1e-8, end_strain=0.3,
                          strains=np.linspace(0, 0.3, 301), profile_strains=(0.3,))
    P = scn.params
    assert laws.tau(P, P.a0) == pytest.approx(8e-7, rel=1e-3)
    elastic = r.strain < 0.9 * P.s0 / P.G
    np.testing.assert_allclose(r.stress[elastic], scn.loading.s_init + P.G * r.strain[elastic],
                               rtol=1e-6)
    peak = r.strain[np.argmax(r.stress)]
    assert P.s0 / P.G < peak < 0.2
    assert 1e-6 < r.at(0.3, "a_center") < 1e-5          # comminuted band: a few micrometres
    assert r.at(0.3, "a_edge") > 0.9 * P.a0             # outside it the grains barely break
    assert 0.05 < r.at(0.3, "band_width") < 0.5
    prof = r.profiles[0.3]
    assert np.argmax(prof["gdot_pl"]) in (49, 50)


def test_spatial_convergence_second_order():
    # diffusion-limited to strain 0.2 with D0 raised so that diffusion shapes the profiles
    # (at D0 = 1 the diffusion term changes the stress by ~1e-9 only)
    scn = scenario.load("diffusion-limited").with_options(D0=1e7)
    vals = {}
    for n in (50, 100, 200):
        r = R.solve_reference(scn, n_cells=n, rtol=1e-10, atol=1e-12, end_strain=0.2,
                              strains=np.linspace(0, 0.2, 21))
        vals[n] = (r.stress[-1], r.a_center[-1], r.chi_center[-1])
    orders = R.observed_order(vals[50], vals[100], vals[200])
    assert np.all(orders > 1.5), orders
    assert np.all(orders < 2.5), orders


def test_spatial_convergence_paper_parameters():
    # the paper's diffusion-limited case: a_center at strain 0.3, after the grain-splitting burst
    scn = scenario.load("diffusion-limited")
    a_c = [R.solve_reference(scn, n_cells=n, rtol=1e-10, atol=1e-12, end_strain=0.3,
                             strains=np.linspace(0, 0.3, 31)).a_center[-1] for n in (100, 200, 400)]
    assert 1.5 < R.observed_order(*a_c) < 2.5
    extrapolated, err = R.richardson(a_c[1], a_c[2], 2.0)
    assert abs(err / extrapolated) < 1e-4


@pytest.mark.parametrize("n_cells", [41, 40])
def test_symmetry_about_y0(n_cells):
    grid = R.make_grid(1.0, n_cells, 4.0)
    np.testing.assert_array_equal(grid.centers, -grid.centers[::-1])
    np.testing.assert_array_equal(grid.widths, grid.widths[::-1])
    assert grid.faces[0] == -1.0 and grid.faces[-1] == 1.0
    assert np.sum(grid.widths) == pytest.approx(2.0, rel=1e-14)
    assert np.all(np.diff(grid.widths[n_cells // 2:]) > 0)       # fine at y = 0
    scn = scenario.load("disorder-limited")
    r = R.solve_reference(scn, n_cells=n_cells, rtol=1e-8, atol=1e-10, end_strain=0.3,
                          strains=np.linspace(0, 0.3, 31), profile_strains=(0.2, 0.3))
    for p in r.profiles.values():
        for q in ("chi", "a", "gdot_pl"):
            v = p[q]
            assert np.max(np.abs(v - v[::-1])) <= 1e-9 * np.max(np.abs(v)), q


def test_richardson_and_observed_order_on_known_sequence():
    exact = lambda h: 1.0 + 3.0 * h ** 2
    ext, err = R.richardson(exact(0.1), exact(0.05), 2.0)
    assert ext == pytest.approx(1.0, abs=1e-14)
    assert err == pytest.approx(1.0 - exact(0.05), rel=1e-12)
    v = lambda h: 1.0 + 3.0 * h ** 2 - 0.5 * h ** 4     # extrapolation leaves O(h^4)
    h = 0.1
    ext, err = R.richardson(v(h), v(h / 2), 2.0)
    assert ext == pytest.approx(1.0, abs=2e-5)
    assert err == pytest.approx(1.0 - v(h / 2), rel=2e-3)
    assert R.observed_order(v(h), v(h / 2), v(h / 4)) == pytest.approx(2.0, abs=5e-3)
    assert R.observed_order(exact(0.1), exact(0.05), exact(0.025)) == pytest.approx(2.0, abs=1e-9)
    ext3, _ = R.richardson(1 + 2 * 0.3 ** 3, 1 + 2 * 0.1 ** 3, 3.0, ratio=3.0)
    assert ext3 == pytest.approx(1.0, abs=1e-14)
    arr, _ = R.richardson(np.array([exact(h), 2 * exact(h)]),
                          np.array([exact(h / 2), 2 * exact(h / 2)]), 2.0)
    np.testing.assert_allclose(arr, [1.0, 2.0], rtol=1e-13)


def test_half_max_width_and_centre_values():
    y = np.linspace(-0.95, 0.95, 20)
    tent = np.maximum(0.0, 1.0 - np.abs(y) / 0.5)
    # linear interpolation of a tent between its nodes: width where > 1/2 is about 0.5
    assert R.half_max_width(y, tent, 1.0) == pytest.approx(0.5, abs=0.1)
    assert R.half_max_width(y, np.ones_like(y), 1.0) == pytest.approx(2.0)
    assert np.isnan(R.half_max_width(y, np.zeros_like(y), 1.0))
    # exact for a piecewise linear profile whose kinks sit on the nodes
    yy = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    assert R.half_max_width(yy, np.array([0.0, 0.0, 1.0, 0.0, 0.0]), 1.0) == pytest.approx(0.5)
    g_odd, g_even = R.make_grid(1.0, 5, 1.0), R.make_grid(1.0, 4, 1.0)
    assert R.center_value(g_odd, g_odd.centers ** 2 + 1) == 1.0
    assert R.center_value(g_even, g_even.centers + 3) == pytest.approx(3.0)
    assert R.edge_value(g_even, 1 + np.abs(g_even.centers)) == pytest.approx(2.0)


def test_cli_writes_json(tmp_path):
    out = tmp_path / "ref.json"
    rc = R.main(["diffusion-limited", "--n-cells", "20", "--end-strain", "0.2", "--n-out", "21",
                 "--profiles", "0.1,0.2", "--rtol", "1e-6", "--atol", "1e-8", "--out", str(out)])
    assert rc == 0
    data = json.loads(out.read_text())
    assert len(data["strain"]) == 21 and len(data["stress"]) == 21
    assert set(data["profiles"]) == {"0.1", "0.2"}
    assert set(data["profiles"]["0.2"]) == {"y", "chi", "a", "gdot_pl"}
    for key in ("a_center", "a_edge", "band_width", "wall_time", "nfev", "njev", "nlu"):
        assert key in data
    assert R.main(["no-such-scenario"]) == 2
