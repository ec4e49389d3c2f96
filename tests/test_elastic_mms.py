"""Manufactured solutions of the coupled chi part of the elastic layer (fem_gouge.forms.ElasticForms,
docs/layer.md "Checks"): one implicit step whose new state is prescribed smooth 2-D fields
w, gamma_pl, chi, a on [0, 1] x [-1, 1], the stress above yield everywhere (so that gdot_pl and
with it the chi source and the gdot_pl-weighted diffusion act), and a base state chosen so that
the step maps it exactly onto them:

    gamma_n = gamma - dt gdot_pl(|tau|, chi, a) tau/|tau|     (the flow rows have no source)
    a_n     = a - dt adot(|tau|, chi, a)                      (eq:adot3, no source either)
    chi_n   = chi - dt chidot,  chi_extra = chidot - chi_rate_strong(|tau|, chi, a)
    w_extra = -div tau,  tau = G (grad w - gamma)

chidot is a prescribed rate: the exact step then moves chi (by up to 1/4 of its
variation), so that a law evaluated at the old state instead of the new one shows.  The
sources are UFL's exact derivatives of the manufactured fields.  chi and a vary in x and y
with d/dn (a^3 chi) = 0 on the boundary (the natural condition of the diffusion integral);
tau_x = 0 at x = 0, 1 (traction-free ends); w is held at its exact values on y = +-1.  Errors
in L2 on meshes of n x 2n squares (two triangles each), n = 8, 16, 32.

Measured orders (2026-12-17, dolfinx 0.5.2): a uniform stress with diffusion: chi 1.86, 1.92
and a 1.98, 1.99; a stress varying in x and y (tau_x != 0) without diffusion: chi 1.94,
1.91, a 1.95, 1.92, tau 0.99, 1.00; with both (D0 = 1e9): chi 1.96, 1.98, a 1.99, 2.00.
The last case is the one that needs the facet term of the diffusion integral (gdot_pl of the
DG0 stress jumps between cells; ElasticForms): without it the chi error stalls (0.052, 0.043,
0.043).
"""
import numpy as np
import ufl
from mpi4py import MPI

from conftest import integral
from fem_gouge import compat, laws
from fem_gouge.forms import ElasticForms, chi_rate_strong
from fem_gouge.params import Params
from fem_gouge.solver import BorderedSolver, NewtonOptions

W, L = 1.0, 1.0
DT = 1e-4           # the chi source relaxes at ~5e4 /s: the step is dominated by the operator
CHI0 = 0.15         # chi > chi_hat0: the source is a stabilising reaction
MESHES = (8, 16, 32)

# (params, stress varying in x and y).  kappa0 = 0.01 with diffusion: at kappa0 = 0.1 Newton
# diverges on this step (by the linearised estimate, breakage turns the diffusion of a^3 chi
# backward through the dependence of adot on chi: dt |d adot/d chi| 3 chi / a ~ 4 > 1 here,
# 0.4 at kappa0 = 0.01), and a DT small enough for it would let the time term dominate.
UNIFORM_DIFFUSION = (Params(D0=3e9, kappa0=0.01), False)
VARYING_SOURCE = (Params(D0=0.0), True)
VARYING_DIFFUSION = (Params(D0=1e9, kappa0=0.0), True)


def exact(P, x, varying):
    """(w, gamma, chi, chidot, a) as UFL of the coordinates x; a uniform stress
    tau = (0, G 0.18) unless varying."""
    cx, cy = ufl.cos(np.pi * x[0] / W), ufl.cos(np.pi * x[1] / L)
    chi = CHI0 + 0.02 * cx * cy + 0.01 * ufl.cos(2 * np.pi * x[1] / L)
    chidot = 50.0 * cx * cy
    a = P.a0 * (0.8 + 0.15 * cx * cy)
    if varying:
        w = 0.3 * x[1] + 0.01 * ufl.sin(np.pi * x[1] / (2 * L)) * cx
        gamma = ufl.as_vector((0.02 * ufl.sin(np.pi * x[0] / W) * ufl.cos(np.pi * x[1] / (2 * L)),
                               0.12 + 0.01 * cy * (1 + x[0])))
    else:   # (UFL folds a constant vector to one without a mesh: keep an x in it)
        w = 0.3 * x[1]
        gamma = ufl.as_vector((1e-14 * x[0], 0.12 + 1e-14 * x[0]))
    return w, gamma, chi, chidot, a


def solve(case, n):
    """Relative L2 errors (chi against its variation, a, tau) of the step on n x 2n squares,
    and the diagnostics (min |tau|/s0, max |tau_x|/s0, diffusion/source) of the exact state."""
    P, varying = case
    mesh = compat.rectangle_mesh(MPI.COMM_WORLD, 0.0, -L, W, L, n, 2 * n)
    x = ufl.SpatialCoordinate(mesh)
    w_e, g_e, chi_e, chidot_e, a_e = exact(P, x, varying)
    tau_e = P.G * (ufl.grad(w_e) - g_e)
    tn_e = ufl.sqrt(ufl.dot(tau_e, tau_e))
    gdot_e = laws.gdot_pl(P, tn_e, chi_e, a_e)
    fm = ElasticForms(P, mesh, gdot=0.0, L=L, evolve_a=True, w_extra=-ufl.div(tau_e),
                      chi_extra=chidot_e - chi_rate_strong(P, tn_e, chi_e, a_e))
    compat.set_constant(fm.dt, DT)

    def nodal(name, expr):
        V, dofs = fm.sub[name]
        f = compat.function(V)
        compat.interpolate(f, compat.expression(expr, V))
        return dofs, compat.values(f)

    base, u = compat.values(fm.u_n), compat.values(fm.u)
    for name, expr in (("w", w_e), ("gamma", g_e - DT * gdot_e * tau_e / tn_e),
                       ("chi", chi_e - DT * chidot_e),
                       ("a", a_e - DT * laws.a_rate(P, tn_e, chi_e, a_e))):
        dofs, vals = nodal(name, expr)
        base[dofs] = vals
    u[:] = base                                  # w exact (its boundary rows are driven)
    for name, expr in (("gamma", g_e), ("chi", 0.98 * chi_e), ("a", a_e)):
        dofs, vals = nodal(name, expr)           # chi 2 % off the answer
        u[dofs] = vals
    solver = BorderedSolver(fm, NewtonOptions(rtol=1e-12, atol=1e-14, max_it=30,
                                              linear_solver="lu"))
    ok, _, reason = solver.solve()
    assert ok, reason

    def rel(err, ref):
        return np.sqrt(integral(mesh, err, 6) / integral(mesh, ref, 6))
    errs = (rel((fm.chi - chi_e) ** 2, (chi_e - CHI0) ** 2), rel((fm.a - a_e) ** 2, a_e ** 2),
            rel(ufl.dot(fm.tau - tau_e, fm.tau - tau_e), ufl.dot(tau_e, tau_e)))
    _, tn = nodal("chi", tn_e)
    _, tx = nodal("chi", tau_e[0])
    diff = gdot_e / a_e ** 3 * ufl.div(laws.diffusivity_chi(P, a_e) * ufl.grad(a_e ** 3 * chi_e))
    ratio = integral(mesh, abs(diff), 6) / integral(mesh, abs(laws.chi_source(P, tn_e, chi_e,
                                                                            a_e)), 6)
    return np.array(errs), (tn.min() / P.s0, np.abs(tx).max() / P.s0, ratio)


def orders(case):
    results = [solve(case, n) for n in MESHES]
    errs = np.array([r[0] for r in results])
    return np.log2(errs[:-1] / errs[1:]), errs, results[0][1]


def test_uniform_stress_with_diffusion_converges_at_second_order():
    """chi and a varying in 2-D, the diffusion as strong as a third of the source."""
    p, errs, (tn_min, _, ratio) = orders(UNIFORM_DIFFUSION)
    print("errors (chi, a, tau)", errs, "orders", p)
    assert tn_min > 1.0 and 0.1 < ratio < 10, (tn_min, ratio)
    assert np.all(p[:, :2] > 1.8), p


def test_varying_stress_source_converges_at_second_order():
    """|tau| varying in x and y (tau_x up to 0.27 s0) in the chi source and the flow; no
    diffusion (D0 = 0)."""
    p, errs, (tn_min, tx_max, _) = orders(VARYING_SOURCE)
    print("errors (chi, a, tau)", errs, "orders", p)
    assert tn_min > 1.0 and tx_max > 0.05, (tn_min, tx_max)
    assert np.all(p[:, :2] > 1.8), p
    assert np.all(p[:, 2] > 0.9), p                 # tau: first order (DG0)


def test_varying_stress_with_diffusion_converges():
    p, errs, (_, _, ratio) = orders(VARYING_DIFFUSION)
    print("errors (chi, a, tau)", errs, "orders", p, "diffusion/source", ratio)
    assert np.all(p[:, 0] > 1.8), p
