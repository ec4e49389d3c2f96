"""Manufactured solutions for the chi operator of eq:chidot2 (source + diffusion through
div(a^2 grad(a^3 chi)) with the gdot_pl-weighted test function), with a(y) and s fixed and
spatially varying a and gdot_pl: observed L2 order ~ 2 on graded meshes refined by halving
h_min and h_max together; and the same for the extended system of the transient closure
(chi, Lambda, mu with eq:Lambda and eq:m, every field varying in y)."""
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from conftest import integral
from fem_gouge import compat, laws
from fem_gouge.forms import BandForms, chi_rate_strong
from fem_gouge.mesh import interval_mesh
from fem_gouge.params import Params
from fem_gouge.solver import BorderedSolver, NewtonOptions

# chi > chi_hat0 so that the source is a stabilising reaction; D0 large so that diffusion is
# as strong as the source on this 1 m domain; zero-flux ends (d/dy of chi and a vanish at +-L).
PARAMS = {"quasi-stationary": Params(D0=3e9),
          # every term of eq:Lambda and eq:m: exact eq:Lambda_eq, tanh T, thermal noise
          "transient": Params(D0=3e9, closure="transient", Lambda_eq_law="exact", T_law="tanh",
                              rho=0.02)}
L = 1.0
S = 20e6


def exact(y, transient):
    chi = 0.15 + 0.02 * ufl.cos(np.pi * y / L) + 0.01 * ufl.cos(2 * np.pi * y / L)
    a = PARAMS["quasi-stationary"].a0 * (0.8 + 0.2 * ufl.cos(np.pi * y / L))
    stz = (2.5e-3 * (1 + 0.3 * ufl.cos(np.pi * y / L)), 1.0 + 0.2 * ufl.cos(2 * np.pi * y / L)) \
        if transient else None
    return chi, a, stz


def solve(h, closure):
    P = PARAMS[closure]
    transient = closure == "transient"
    mesh = interval_mesh(MPI.COMM_WORLD, L=L, h_min=h, h_max=4 * h, fine_width=0.3)
    y = ufl.SpatialCoordinate(mesh)[0]
    chi_ex, a_ex, stz_ex = exact(y, transient)
    s = compat.constant(mesh, S)
    # sources that make (chi_ex, stz_ex) the exact stationary solution
    extra = {"chi": -chi_rate_strong(P, s, chi_ex, a_ex, stz_ex)}
    if transient:
        extra.update(Lambda=-laws.Lambda_rate(P, s, chi_ex, a_ex, stz_ex),
                     mu=-laws.mu_rate(P, s, chi_ex, a_ex, stz_ex))
    fm = BandForms(P, mesh, gdot=0.1, evolve_a=False, a_given=a_ex, evolve_s=False, extra=extra)
    compat.set_constant(fm.s, S)
    compat.set_constant(fm.dt, 1e3)                   # one long, practically stationary step
    u_ex = ufl.as_vector([chi_ex, *stz_ex]) if transient else chi_ex
    compat.interpolate(fm.u_n, compat.expression(u_ex, fm.V))
    compat.values(fm.u)[:] = compat.values(fm.u_n) * 0.98   # start Newton off the answer
    solver = BorderedSolver(fm, NewtonOptions(rtol=1e-11, atol=1e-12, max_it=50,
                                                linear_solver="lu"))
    ok, its, reason = solver.solve()
    assert ok, reason

    def norm(expr):
        return np.sqrt(integral(mesh, expr, 8))

    fields = [(fm.chi, chi_ex)] + (list(zip(fm.stz, stz_ex)) if transient else [])
    errs = [norm((u - e) ** 2) / norm(e ** 2) for u, e in fields]
    # the operator really acts: diffusion and source are both O(1) against each other
    g = laws.gdot_pl(P, s, chi_ex, a_ex, stz_ex)
    diff = g / a_ex**3 * ufl.div(laws.diffusivity_chi(P, a_ex) * ufl.grad(a_ex**3 * chi_ex))
    dn = compat.form(abs(diff) * compat.gauss_measure(mesh, 6))
    sn = compat.form(abs(laws.chi_source(P, s, chi_ex, a_ex, stz_ex))
                     * compat.gauss_measure(mesh, 6))
    ratio = compat.assemble_scalar_local(dn) / compat.assemble_scalar_local(sn)
    return errs, compat.num_cells_global(mesh), ratio


@pytest.mark.parametrize("closure", list(PARAMS))
def test_manufactured_band_operator_converges_at_second_order(closure):
    results = [solve(h, closure) for h in (0.02, 0.01, 0.005, 0.0025)]
    errs = np.array([r[0] for r in results])             # (meshes, fields)
    cells = np.array([r[1] for r in results])
    assert 0.1 < results[0][2] < 10, f"diffusion/source ratio {results[0][2]}"
    orders = np.log(errs[:-1] / errs[1:]) / np.log(cells[1:] / cells[:-1])[:, None]
    print("cells", cells, "errors", errs, "orders", orders)
    assert np.all(orders > 1.8), orders
