"""The elastic layer (kind 'elastic-layer', fem_gouge.elastic): the x-invariant limit is the 1-D
band (series and profiles to 1e-8, fixed steps); the Jacobian of one step against central finite
differences; a manufactured solution of the elastic part converges at its orders in h; the
energy budget (elastic energy + plastic work = boundary work) closes to the time-integration
error."""
import dataclasses

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from conftest import integral
from fem_gouge import compat, scenario
from fem_gouge.band import BandProblem
from fem_gouge.band_outputs import SERIES_COLUMNS
from fem_gouge.elastic import ElasticLayerProblem, MidPlane
from fem_gouge.energy import DIFFUSION, RESIDUAL
from fem_gouge.forms import ElasticForms
from fem_gouge.params import Params
from fem_gouge.runner import simulate
from fem_gouge.solver import BorderedSolver, NewtonOptions
from fem_gouge.widths import integral_width, level_set_reach

END = 0.17      # just past the stress peak: the band has formed
# fixed steps, Newton to 1e-10: adaptive runs take the same steps only while every
# accept/reject falls the same way, and the two problems' error norms differ (gamma vs s)
FIXED = dict(fixed_dt=True, integrator="bdf2", dt_initial_strain=2.5e-4)


def coarse(kind="band", **kw):
    scn = scenario.load("disorder-limited").with_options(h_min=1e-2, h_max=5e-2, rtol=1e-4,
                                                         end_strain=END)
    return dataclasses.replace(scn, kind=kind).with_options(**kw)


def test_x_invariant_elastic_layer_reproduces_the_band():
    band = BandProblem(coarse(**FIXED))
    s1, _ = simulate(band.scn, band)
    scn = coarse("elastic-layer", W=0.1, nx=2, cell_type="quadrilateral", **FIXED)
    layer = ElasticLayerProblem(scn)
    s2, _ = simulate(scn, layer)
    assert s1["stress"].max() > 15e6 and s1["a_center"][-1] < 0.5 * s1["a_center"][0]
    assert len(s1["time"]) == len(s2["time"])
    for key in ("time",) + SERIES_COLUMNS:
        # the diffusion work (and the residual, beside it) hold the Newton error of the chi
        # equation (fem_gouge.energy.diffusion_rate): judged against the plastic work
        scale = s1["plastic_work"] if key in (DIFFUSION, RESIDUAL) else s1[key]
        ref = max(np.abs(scale).max(), 1e-300)
        assert np.abs(s1[key] - s2[key]).max() <= 1e-8 * ref, key
    p1, p2 = band.profile(), layer.profile()
    np.testing.assert_allclose(p2["y"], p1["y"], atol=1e-13)
    for key in ("chi", "a", "gdot_pl", "plastic_strain", "Lambda"):
        assert np.abs(p1[key] - p2[key]).max() <= 1e-8 * np.abs(p1[key]).max(), key
    # the stress field is uniform: |tau| = the band's s along the mid-line, tau_x = 0
    np.testing.assert_allclose(p2["tau_norm"], s1["stress"][-1], rtol=1e-8)
    tau = compat.values(layer.output_fields()["tau"])
    assert np.abs(tau[0::2]).max() <= 1e-8 * s1["stress"][-1]
    # the integral width is the band's 2 L <g>^2 / <g^2>, the means by the vertex rule (on
    # the band's P1 nodes the trapezoidal rule)
    y, g = p1["y"], p1["gdot_pl"]
    thickness = y[-1] - y[0]
    width = integral_width(thickness, np.trapz(g, y) / thickness, np.trapz(g ** 2, y) / thickness)
    assert 0.05 < width < 0.5 * thickness
    assert abs(s2["integral_band_width"][-1] - width) <= 1e-8 * width


def test_integral_width_of_uniform_bands():
    """A band of uniform rate over b of a layer 2: width b; the whole layer flowing alike: 2;
    no flow: 0."""
    for b in (0.1, 0.7, 2.0):
        g0 = 3.0
        assert integral_width(2.0, g0 * b / 2.0, g0 ** 2 * b / 2.0) == pytest.approx(b, rel=1e-15)
    assert integral_width(2.0, 0.0, 0.0) == 0.0


def test_component_spaces_map_into_V_as_collapse_does():
    """compat.sub_space_dofs (each component's own space matched to V cell by cell) against
    V.sub(i).collapse(): a field written into V through either map fills the same dofs of V
    with the same values (checked on both cell types; a cell-wise map that mixes up the
    components or the cells fails this)."""
    P = Params(kappa0=1.0)
    for quad in (False, True):
        mesh = compat.rectangle_mesh(MPI.COMM_WORLD, 0.0, -1.0, 0.3, 1.0, 3, 5) if not quad \
            else ElasticLayerProblem(coarse("elastic-layer", W=0.3, nx=3,
                                            cell_type="quadrilateral")).mesh
        fm = ElasticForms(P, mesh, gdot=0.1, L=1.0)
        assert fm.components == ("w", "gamma", "chi", "a")
        for i, name in enumerate(fm.components):
            (Vi, dofs), (Vc, dofs_c) = fm.sub[name], fm.V.sub(i).collapse()
            into_V = []
            for V, d in ((Vi, dofs), (Vc, np.asarray(dofs_c))):
                xy = compat.dof_coordinates(V)
                f = 1.0 + (i + 1) * xy[:, 0] + xy[:, 1] ** 2
                u = np.full(len(compat.values(fm.u)), np.nan)
                u[d] = np.column_stack([f, -f]).ravel() if name == "gamma" else f
                into_V.append(u)
            np.testing.assert_array_equal(np.isnan(into_V[0]), np.isnan(into_V[1]))
            np.testing.assert_allclose(into_V[0], into_V[1], rtol=0, atol=1e-14)


def _jacobian_state(fm, P):
    """A state with tau varying in both directions, above yield in the middle, chi and a
    varying, and a base slightly different."""
    u, un = compat.values(fm.u), compat.values(fm.u_n)
    for name, f in (("w", lambda x, y: 0.3 * y + 0.02 * np.sin(3 * x) * np.cos(y)),
                    ("chi", lambda x, y: 0.07 + 0.03 / np.cosh(6 * y) + 0.005 * x),
                    ("a", lambda x, y: P.a0 * (1 - 0.6 / np.cosh(4 * y)))):
        Vi, dofs = fm.sub[name]
        xy = compat.dof_coordinates(Vi)
        u[dofs] = f(xy[:, 0], xy[:, 1])
    Vg, g_dofs = fm.sub["gamma"]
    mid = compat.dof_coordinates(Vg)
    u[g_dofs[0::2]] = 1e-3 * np.sin(5 * mid[:, 0])
    u[g_dofs[1::2]] = 0.3 - 0.16 / np.cosh(3 * mid[:, 1])     # tau_y ~ 17.6 MPa at y = 0
    un[:] = u
    un[fm.sub["chi"][1]] -= 2e-3
    un[fm.sub["a"][1]] *= 1.05
    un[g_dofs] -= 1e-4
    compat.set_constant(fm.dt, 2e-3)


def test_newton_test_sees_the_updates_in_the_state_layout():
    """The stepper's NewtonTest measures each update against scales in the problem's state
    layout (components in turn), not in V's dof order: the updates it is shown add up to the
    change of the state over the step, entry by entry (in V's order they did not, and the
    Newton iterations then depended on the partition)."""
    from fem_gouge.stepping import NewtonTest
    prob = ElasticLayerProblem(coarse("elastic-layer", W=0.3, nx=3))
    u0 = prob.state()
    Vw = prob.forms.sub["w"][0]
    y = compat.dof_coordinates(Vw)[:compat.owned_nodes(Vw), 1]
    u0[prob.blocks["w"]] = 1.2 * prob.P.s0 / prob.P.G * y        # above yield: gamma flows
    prob.set_state(u0)
    seen = []

    def norm(dy):
        seen.append(dy.copy())
        return float(np.abs(dy).max()) / 1e-12
    ok, its, _ = prob.try_step(0.0, 1e-4 / prob.scn.loading.gdot,
                               newton=NewtonTest(norm, 1.0, 30, patient=True))
    assert ok and its >= 2
    change = prob.trial_state() - u0
    assert np.abs(change[prob.blocks["gamma"]]).max() > 1e-7      # the step moves gamma
    np.testing.assert_allclose(-np.sum(seen, axis=0), change, rtol=0,
                               atol=1e-10 * np.abs(change).max())


def _dense(A) -> np.ndarray:
    ai, aj, av = A.getValuesCSR()
    dense = np.zeros(A.getSize())
    dense[np.repeat(np.arange(len(ai) - 1), np.diff(ai)), aj] = av
    return dense


def test_jacobian_layout_drops_only_zeros():
    """The solver's cut layout (forms.COUPLINGS, solver._cut_layout) holds every nonzero:
    the Jacobian assembled into it equals the one in dolfinx's layout (every component against
    every other, in each cell and facet pair), which has more than twice its entries."""
    P = Params(D0=1e8)
    mesh = compat.rectangle_mesh(MPI.COMM_SELF, 0.0, -1.0, 0.6, 1.0, 4, 8)
    fm = ElasticForms(P, mesh, gdot=0.1, L=1.0)
    solver = BorderedSolver(fm, NewtonOptions(rtol=1e-10, max_it=30, linear_solver="lu"))
    _jacobian_state(fm, P)
    full = compat.create_matrix(solver.J_c)
    compat.assemble_matrix_into(full, solver.J_c)
    cut = solver._field_matrix(1.0)
    np.testing.assert_array_equal(_dense(cut), _dense(full))
    assert full.getInfo()["nz_allocated"] > 2 * cut.getInfo()["nz_allocated"]


def test_jacobian_matches_finite_differences():
    P = Params(D0=1e8)
    mesh = compat.rectangle_mesh(MPI.COMM_WORLD, 0.0, -1.0, 0.3, 1.0, 2, 6)
    fm = ElasticForms(P, mesh, gdot=0.1, L=1.0)
    solver = BorderedSolver(fm, NewtonOptions(rtol=1e-10, max_it=30, linear_solver="lu"))
    _jacobian_state(fm, P)
    x0 = solver.pack()
    r0, J = solver.evaluate(x0)
    N = J.shape[0]
    Jfd = np.empty_like(J)
    for j in range(N):
        col = []
        for sign in (+1, -1):
            x = x0.copy()
            x[j] += sign * 1e-6
            col.append(solver.evaluate(x)[0])
        Jfd[:, j] = (col[0] - col[1]) / 2e-6
    solver.evaluate(x0)
    layout = fm.row_layout()
    assert len(layout.driven) and len(layout.algebraic)
    # every block is exercised: above yield in some cells (the flow depends on chi there),
    # below it in others; the flow rows depend on w (through tau), the chi rows on gamma
    g_rows, w_cols, c_cols = fm.owned("gamma"), fm.owned("w"), fm.owned("chi")
    flowing = np.abs(J[np.ix_(g_rows, c_cols)]).max(axis=1) > 0
    assert flowing.any() and not flowing.all()
    assert np.abs(J[np.ix_(g_rows, w_cols)]).max() > 1e-3
    assert np.abs(J[np.ix_(c_cols, g_rows)]).max() > 1e-3
    err = np.abs(J - Jfd).max()
    assert err <= 1e-5 * np.abs(J).max(), err


def _mms_error(n):
    """The elastic part alone: gamma fixed (below yield nothing flows), w from equilibrium with
    a body source; errors of w (L2) and tau (L2) against the exact fields."""
    P = Params()
    W, L = 0.5, 1.0
    mesh = compat.rectangle_mesh(MPI.COMM_WORLD, 0.0, -L, W, L, n, 4 * n)
    x = ufl.SpatialCoordinate(mesh)
    w_e = 1e-3 * (x[1] + 0.5 * ufl.sin(np.pi * x[1] / (2 * L)) * ufl.cos(np.pi * x[0] / W))
    g_e = ufl.as_vector((0.0, 2e-4 * ufl.cos(np.pi * x[1] / L) * (1 + x[0])))
    tau_e = P.G * (ufl.grad(w_e) - g_e)                 # tau_x = 0 at x = 0, W
    fm = ElasticForms(P, mesh, gdot=0.0, L=L, w_extra=-ufl.div(tau_e))
    Vw, w_dofs = fm.sub["w"]
    Vg, g_dofs = fm.sub["gamma"]
    base = compat.values(fm.u_n)
    for V, dofs, expr in ((Vw, w_dofs, w_e), (Vg, g_dofs, g_e)):
        f = compat.function(V)
        compat.interpolate(f, compat.expression(expr, V))
        base[dofs] = compat.values(f)
    base[fm.sub["chi"][1]] = 0.06
    if fm.evolve_a:
        base[fm.sub["a"][1]] = P.a0
    compat.values(fm.u)[:] = base
    compat.values(fm.u)[w_dofs] *= 0.9        # interior w off the answer (boundary: driven)
    compat.set_constant(fm.dt, 1.0)
    solver = BorderedSolver(fm, NewtonOptions(rtol=1e-12, atol=1e-14, max_it=20,
                                              linear_solver="lu"))
    ok, _, reason = solver.solve()
    assert ok, reason
    def norm(e):
        return np.sqrt(integral(mesh, e, 6))
    e_w = norm((fm.w - w_e) ** 2) / norm(w_e ** 2)
    e_tau = norm(ufl.dot(fm.tau - tau_e, fm.tau - tau_e)) / norm(ufl.dot(tau_e, tau_e))
    assert norm(ufl.dot(tau_e, tau_e)) / np.sqrt(2 * W * L) < 0.1 * P.s0   # below yield
    return e_w, e_tau


def test_manufactured_elastic_part_converges():
    errs = np.array([_mms_error(n) for n in (4, 8, 16)])
    orders = np.log2(errs[:-1] / errs[1:])
    print("errors (w, tau)", errs, "orders", orders)
    assert np.all(orders[:, 0] > 1.8), orders        # w: L2, second order
    assert np.all(orders[:, 1] > 0.9), orders        # tau = G (grad w - gamma): first order


def test_level_set_reach_finds_an_exponential_front_between_nodes():
    """The tip column's measure: a front f = level exp(-(x - x_f)/lam) is found at x_f wherever
    it lies between the nodes (log f is linear); f = 0 beyond: linear; nothing above the level:
    0; above it up to the last node: that node; nodes before start do not count."""
    x = np.linspace(0.0, 1.0, 11)
    for x_f in (0.23, 0.5, 0.871):
        f = 0.1 * np.exp(-(x - x_f) / 0.01)
        assert abs(level_set_reach(x, f, 0.1, 0.0) - x_f) < 1e-12
        assert abs(level_set_reach(x, f, 0.1, 0.2) - (x_f - 0.2)) < 1e-12
    f = np.where(x < 0.45, 1.0, 0.0)          # 1 at 0.4, 0 at 0.5: linear, half-way for 0.5
    assert abs(level_set_reach(x, f, 0.5, 0.0) - 0.45) < 1e-12
    assert level_set_reach(x, np.zeros_like(x), 0.1, 0.0) == 0.0
    assert level_set_reach(x, np.ones_like(x), 0.1, 0.3) == 0.7
    assert level_set_reach(x, np.where(x < 0.25, 1.0, 0.0), 0.1, 0.3) == 0.0


def test_a_band_runs_from_the_weak_spot_in_the_elastic_layer_only():
    """Scene (a) on a small mesh (the mirror half W = 1 of a 2 m periodic layer, the spot at
    x = 0): on the elastic layer the band reaches the far end, the tip passing every distance in
    turn; on the thin layer with the same initial state the flowing zone stays near the spot
    (the same measure, MidPlane.tip, from the fields at every step)."""
    scn = scenario.load("elastic-weak-spot").with_options(W=1.0, h_min=0.1, h_max=0.4,
                                                          end_strain=0.18, output_every=0)
    g = scn.loading.gdot
    s, _ = simulate(scn, ElasticLayerProblem(scn))
    # the far end: x = 1 to the round-off of the mesh's node coordinates (extruded in columns)
    assert s["tip"][0] == 0.0 and s["tip"].max() == pytest.approx(1.0, abs=1e-12)
    reach = np.maximum.accumulate(s["tip"])
    first = [s["time"][np.argmax(reach >= d)] for d in (0.1, 0.3, 0.6, 1.0 - 1e-12)]
    assert np.all(np.diff(first) > 0), first
    thin = dataclasses.replace(scn, kind="layer")
    prob = BandProblem(thin)
    mid = MidPlane(prob.output_fields()["gdot_pl"].function_space, 0.0)
    tips = []
    simulate(thin, prob, needs_state=lambda info: True, on_step=lambda p, row, info: tips.append(
        mid.tip(compat.values(p.output_fields()["gdot_pl"]), g)))
    print("thin layer: farthest reach", max(tips), "m; elastic: the end by", first[-1], "s")
    assert 0.0 < max(tips) < 0.5


def test_energy_budget_closes():
    rtol = 1e-4
    scn = coarse("elastic-layer", W=0.1, nx=2, cell_type="quadrilateral", rtol=rtol,
                 perturbation="cosine", amplitude=0.5, wavenumber=2 * np.pi / 0.1)
    prob = ElasticLayerProblem(scn)
    s, _ = simulate(scn, prob)
    stored = s["elastic_energy"] - s["elastic_energy"][0]
    gap = stored + s["plastic_work"] - s["boundary_work"]
    assert s["plastic_work"][-1] > 0.3 * stored[-1] > 0
    rel = np.abs(gap).max() / s["boundary_work"][-1]
    print("energy budget: max |gap| / boundary work", rel)
    assert rel < 1e-4, rel        # measured 7.6e-6
