"""Manufactured solution for the chi operator of eq:chidot2 (source + diffusion through
div(a^2 grad(a^3 chi)) with the gdot_pl-weighted test function), with a(y) and s fixed and
spatially varying a and gdot_pl: observed L2 order ~ 2 on graded meshes refined by halving
h_min and h_max together."""
import numpy as np
import ufl
from mpi4py import MPI

from fem_gouge import compat, laws
from fem_gouge.forms import BandForms, chi_rate_strong
from fem_gouge.mesh import interval_mesh
from fem_gouge.params import Params
from fem_gouge.solver import BorderedSolver, NewtonOptions

# chi > chi_hat0 so that the source is a stabilising reaction; D0 large so that diffusion is
# as strong as the source on this 1 m domain; zero-flux ends (d/dy of chi and a vanish at +-L).
P = Params(D0=3e9)
L = 1.0
S = 20e6


def exact(y):
    chi = 0.15 + 0.02 * ufl.cos(np.pi * y / L) + 0.01 * ufl.cos(2 * np.pi * y / L)
    a = P.a0 * (0.8 + 0.2 * ufl.cos(np.pi * y / L))
    return chi, a


def solve(h):
    mesh = interval_mesh(MPI.COMM_WORLD, L=L, h_min=h, h_max=4 * h, fine_width=0.3)
    y = ufl.SpatialCoordinate(mesh)[0]
    chi_ex, a_ex = exact(y)
    s = compat.constant(mesh, S)
    source = -chi_rate_strong(P, s, chi_ex, a_ex)     # makes chi_ex the exact stationary solution
    fm = BandForms(P, mesh, gdot=0.1, evolve_a=False, a_given=a_ex, evolve_s=False,
                   chi_extra=source)
    compat.set_constant(fm.s, S)
    compat.set_constant(fm.dt, 1e3)                   # one long, practically stationary step
    chi0 = compat.expression(chi_ex, fm.V)
    compat.interpolate(fm.u_n, chi0)
    compat.values(fm.u)[:] = compat.values(fm.u_n) * 0.98   # start Newton off the answer
    solver = BorderedSolver(fm, NewtonOptions(rtol=1e-11, atol=1e-12, max_it=50,
                                                linear_solver="lu"))
    ok, its, reason = solver.solve()
    assert ok, reason
    e2 = compat.form((fm.u - chi_ex) ** 2 * compat.gauss_measure(mesh, 8))
    n2 = compat.form(chi_ex ** 2 * compat.gauss_measure(mesh, 8))
    err = np.sqrt(mesh.comm.allreduce(compat.assemble_scalar_local(e2), op=MPI.SUM)
                  / mesh.comm.allreduce(compat.assemble_scalar_local(n2), op=MPI.SUM))
    # the operator really acts: diffusion and source are both O(1) against each other
    g = laws.gdot_pl(P, s, chi_ex, a_ex)
    diff = g / a_ex**3 * ufl.div(laws.diffusivity_chi(P, a_ex) * ufl.grad(a_ex**3 * chi_ex))
    dn = compat.form(abs(diff) * compat.gauss_measure(mesh, 6))
    sn = compat.form(abs(laws.chi_source(P, s, chi_ex, a_ex)) * compat.gauss_measure(mesh, 6))
    ratio = compat.assemble_scalar_local(dn) / compat.assemble_scalar_local(sn)
    return err, compat.num_cells_global(mesh), ratio


def test_manufactured_chi_operator_converges_at_second_order():
    results = [solve(h) for h in (0.02, 0.01, 0.005, 0.0025)]
    errs = np.array([r[0] for r in results])
    cells = np.array([r[1] for r in results])
    assert 0.1 < results[0][2] < 10, f"diffusion/source ratio {results[0][2]}"
    orders = np.log(errs[:-1] / errs[1:]) / np.log(cells[1:] / cells[:-1])
    print("cells", cells, "errors", errs, "orders", orders)
    assert np.all(orders > 1.8), orders
