"""The bordered Jacobian of one implicit step against central finite differences of the residual,
every block (fields, s column, s row, corner), at a state above yield with varying chi and a
(and, with the transient closure, Lambda and mu)."""
import numpy as np
import pytest
from mpi4py import MPI

from fem_gouge import compat
from fem_gouge.forms import BandForms
from fem_gouge.mesh import interval_mesh
from fem_gouge.params import Params
from fem_gouge.scenario import SolverOptions
from fem_gouge.solver import BorderedSolver


def _state(fm, P):
    """A non-trivial state: s = 20 MPa > s0, chi, a, Lambda, mu varying in y, base slightly
    different."""
    y = compat.dof_coordinates(fm.V)[:, 0]
    bs = compat.block_size(fm.V)
    at = {c: slice(i, None, bs) for i, c in enumerate(fm.components)}
    u = compat.values(fm.u)
    u[at["chi"]] = 0.07 + 0.03 / np.cosh(6 * y) + 0.005 * y
    if "a" in at:
        u[at["a"]] = P.a0 * (1 - 0.6 / np.cosh(4 * y))
    if "Lambda" in at:
        u[at["Lambda"]] = 1e-5 * (1 + 0.5 / np.cosh(3 * y))
        u[at["mu"]] = 1.0 + 0.3 * np.cos(2 * y)
    un = compat.values(fm.u_n)
    un[:] = u
    un[at["chi"]] -= 2e-3
    if "a" in at:
        un[at["a"]] *= 1.05
    if "Lambda" in at:
        un[at["Lambda"]] *= 0.9
        un[at["mu"]] += 0.05
    compat.set_constant(fm.s, 20e6)
    compat.set_constant(fm.s_n, 19.9e6)
    compat.set_constant(fm.dt, 2e-3)


TRANSIENT = dict(closure="transient", D0=1e8)


@pytest.mark.parametrize("case", ["breakage", "no-breakage", "no-diffusion", "transient",
                                  "transient-exact-tanh", "transient-no-breakage"])
def test_jacobian_matches_finite_differences(case):
    P = {"breakage": Params(D0=1e8), "no-breakage": Params(kappa0=0.0, D0=1e8),
         "no-diffusion": Params(D0=0.0), "transient": Params(**TRANSIENT),
         "transient-exact-tanh": Params(**TRANSIENT, Lambda_eq_law="exact", T_law="tanh",
                                        rho=0.02),
         "transient-no-breakage": Params(**TRANSIENT, kappa0=0.0)}[case]
    mesh = interval_mesh(MPI.COMM_WORLD, L=1.0, h_min=0.05, h_max=0.2, fine_width=0.3)
    fm = BandForms(P, mesh, gdot=0.1)
    assert fm.evolve_a == (P.kappa0 > 0)
    solver = BorderedSolver(fm, SolverOptions().newton_options())
    _state(fm, P)
    x0 = solver.pack()
    r0, J = solver.evaluate(x0)
    assert np.all(np.isfinite(J)) and np.abs(J[-1, :-1]).max() > 0   # the s row is coupled
    N = J.shape[0]
    assert N == solver.N
    Jfd = np.empty_like(J)
    eps = 1e-6
    for j in range(N):
        for sign in (+1, -1):
            x = x0.copy()
            x[j] += sign * eps
            r, _ = solver.evaluate(x)
            Jfd[:, j] = r if sign > 0 else (Jfd[:, j] - r) / (2 * eps)
    scale = np.abs(Jfd).max()
    err = np.abs(J - Jfd)
    bs = solver.bs
    blocks = {"fields": (slice(0, N - 1), slice(0, N - 1)), "s column": (slice(0, N - 1), N - 1),
              "s row": (N - 1, slice(0, N - 1)), "corner": (N - 1, N - 1)}
    for name, (ri, ci) in blocks.items():
        ref = max(np.abs(Jfd[ri, ci]).max(), 1e-12 * scale)
        assert err[ri, ci].max() <= 1e-5 * ref, (case, name, err[ri, ci].max(), ref)
    if P.D0 > 0:   # the diffusion term couples neighbouring nodes: check those entries alone
        node = np.arange(N - 1) // bs
        off = node[:, None] != node[None, :]
        ref = np.abs(Jfd[:-1, :-1][off]).max()
        # diffusion matters here, against the chi equation's own diagonal
        assert ref > 1e-2 * np.abs(np.diag(Jfd)[:-1][0::bs]).max()
        assert np.abs(J[:-1, :-1] - Jfd[:-1, :-1])[off].max() <= 1e-5 * ref


def test_krylov_newton_step_matches_lu_and_index_sets_split_the_unknowns():
    from fem_gouge.params import ParameterError
    from fem_gouge.solver import NewtonOptions
    mesh = interval_mesh(MPI.COMM_WORLD, L=1.0, h_min=0.05, h_max=0.2, fine_width=0.3)
    P = Params(D0=1e8)
    with pytest.raises(ParameterError, match="linear_solver"):
        BorderedSolver(BandForms(P, mesh, gdot=0.1),
                       NewtonOptions(rtol=1e-10, max_it=30, linear_solver="cg"))
    x = {}
    for name in ("lu", "krylov"):
        fm = BandForms(P, mesh, gdot=0.1)
        solver = BorderedSolver(fm, NewtonOptions(rtol=1e-10, max_it=1, linear_solver=name))
        _state(fm, P)
        solver.solve()                                  # one Newton step from the state
        x[name] = solver.x.array_r.copy()
    assert solver.total_its == 1 and solver.total_linear > 1      # Krylov iterations counted
    np.testing.assert_allclose(x["krylov"], x["lu"], rtol=1e-8, atol=1e-10)
    f, s = solver.index_sets().values()
    assert f.getSize() + s.getSize() == solver.N and s.getSize() == 1
