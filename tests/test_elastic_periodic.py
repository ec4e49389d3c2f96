"""Periodic ends of the elastic layer ([mesh] ends = 'periodic', fem_gouge.periodic): the meshes'
ends match; an x-invariant periodic run is the free-ends run; a weak spot on the seam of a
periodic layer is its mirror half with traction-free ends (structured quadrilaterals, whose
halves mirror exactly: to Newton tolerance); slaves stay their masters; a random chi starts and
stays periodic; the transformed Jacobian against finite differences and its kept part for a
new h; bad options.  1 vs 2 ranks: test_periodic_two_ranks_agree_with_one (mpirun)."""
import dataclasses
import math
import textwrap

import numpy as np
import pytest
from mpi4py import MPI

from conftest import mpirun_npz
from test_elastic import _jacobian_state
from fem_gouge import compat, layer, scenario
from fem_gouge import mesh as M
from fem_gouge.elastic import ElasticLayerProblem
from fem_gouge.forms import ElasticForms
from fem_gouge.params import ParameterError, Params
from fem_gouge.runner import simulate
from fem_gouge.solver import BorderedSolver, NewtonOptions

COMM = MPI.COMM_WORLD
FIXED = dict(fixed_dt=True, integrator="bdf2", dt_initial_strain=2.5e-4)
MIRRORED = ("time", "stress", "mean_gdot_pl", "tip", "plastic_work", "fracture_energy",
            "elastic_energy", "boundary_work")


def _slave_gap(prob) -> float:
    """max |u_slave - u_master| over the pairs, relative to the largest |u| of each
    component (every rank)."""
    fm, u = prob.forms, prob.solver.iterate()
    full = np.concatenate(COMM.allgather(u))
    slaves, masters = fm.pairs
    gap = np.abs(full[slaves] - full[masters])
    comp = np.empty(len(full), dtype=object)
    for name in fm.components:
        comp[np.concatenate(COMM.allgather(fm.owned(name) + prob.solver.f0))] = name
    scale = {c: np.abs(full[comp == c]).max() for c in fm.components}
    return float(max(g / scale[comp[s]] for g, s in zip(gap, slaves)))


@pytest.mark.parametrize("nx", [0, 4])
def test_periodic_mesh_ends_match(nx):
    """layer.geo: the nodes of x = W are those of x = 0 moved by W (unstructured: gmsh's
    periodic constraint; structured: the extrusion)."""
    mesh = M.layer_mesh(COMM, W=0.7, L=1.0, h_min=5e-2, h_max=0.2, fine_width=0.3, nx=nx,
                        periodic=True)
    xy = np.vstack(COMM.allgather(mesh.geometry.x[:, :2]))
    left = np.sort(xy[np.abs(xy[:, 0]) < 1e-12, 1])
    right = np.sort(xy[np.abs(xy[:, 0] - 0.7) < 1e-12, 1])
    assert len(left) == len(right) > 20
    assert np.abs(left - right).max() <= 1e-12


def coarse(**kw):
    scn = scenario.load("disorder-limited").with_options(h_min=2e-2, h_max=1e-1, rtol=1e-4,
                                                         end_strain=0.17)
    return dataclasses.replace(scn, kind="elastic-layer").with_options(**kw)


def test_x_invariant_periodic_layer_is_the_free_one():
    """No x-dependence, nothing for the pairs to do: the same series to 1e-8 (measured 5e-15)."""
    runs = {}
    for ends in ("free", "periodic"):
        scn = coarse(W=0.1, nx=2, cell_type="quadrilateral", ends=ends, **FIXED)
        prob = ElasticLayerProblem(scn)
        runs[ends], _ = simulate(scn, prob)
    assert len(prob.forms.pairs[0]) > 0
    free, per = runs["free"], runs["periodic"]
    assert free["stress"].max() > 15e6 and len(free["time"]) == len(per["time"])
    for key in ("stress", "chi_center", "a_center", "gdot_pl_center", "mean_gdot_pl",
                "plastic_work", "elastic_energy", "boundary_work"):
        ref = np.abs(free[key]).max()
        assert np.abs(per[key] - free[key]).max() <= 1e-8 * ref, key


@pytest.fixture(scope="module")
def mirror_runs():
    """Scene (a) small: the periodic layer [0, 1] with the spot on its seam x = 0 and its
    mirror half [0, 0.5] with the spot on the traction-free end, structured quadrilaterals
    (h_min 0.1 in |y| < 0.3; nx 10 and 5: the half's mesh is the full one's left half, and
    the full mesh is mirror symmetric about x = 0.5), fixed BDF2 steps, Newton to 1e-10,
    D0 = 1 (the chi diffusion's facet term is zero on both mirror lines by symmetry)."""
    base = scenario.load("elastic-weak-spot").with_options(
        h_min=0.1, h_max=0.4, fine_width=0.3, end_strain=0.18, output_every=0,
        cell_type="quadrilateral", columns=False, **FIXED)
    out = {}
    for name, kw in (("half", dict(W=0.5, nx=5)), ("full", dict(W=1.0, nx=10, ends="periodic"))):
        scn = base.with_options(**kw)
        prob = ElasticLayerProblem(scn)
        series, _ = simulate(scn, prob)
        out[name] = (series, prob)
    return out


def test_periodic_spot_is_its_mirror_half(mirror_runs):
    """The same series to 1e-8 relative (measured: 1.4e-9 for tip, 5e-10 mean_gdot_pl, at most
    2.3e-10 the rest: the Newton tolerance 1e-10 of each of the 720 steps) and the same chi and
    a at the half's nodes (the full layer's nodes of x <= 0.5)."""
    (half, p_half), (full, p_full) = mirror_runs["half"], mirror_runs["full"]
    assert half["tip"].max() == pytest.approx(0.5) and half["stress"].max() > 15e6
    assert len(half["time"]) == len(full["time"])
    for key in MIRRORED:
        ref = max(np.abs(half[key]).max(), 1e-300)
        assert np.abs(full[key] - half[key]).max() <= 1e-8 * ref, key
    for name in ("chi", "a"):
        values = []
        for prob in (p_half, p_full):
            f = prob.output_fields()[name]
            n = compat.owned_nodes(f.function_space)
            xy = compat.dof_coordinates(f.function_space)[:n, :2]
            xy, v = (np.concatenate(COMM.allgather(a)) for a in (xy, compat.values(f)[:n]))
            keep = xy[:, 0] <= 0.5 + 1e-12
            order = np.lexsort((np.round(xy[keep, 1], 10), np.round(xy[keep, 0], 10)))
            values.append((xy[keep][order], v[keep][order]))
        (xy_h, v_h), (xy_f, v_f) = values
        np.testing.assert_allclose(xy_f, xy_h, atol=1e-12)
        assert np.abs(v_f - v_h).max() <= 1e-8 * np.abs(v_h).max(), name


def test_slaves_stay_their_masters(mirror_runs):
    """After the 720 steps every slave (w, chi, a on x = 1) equals its master (x = 0) to
    round-off: the constraint rows are linear and solved exactly at every Newton update."""
    _, prob = mirror_runs["full"]
    assert _slave_gap(prob) <= 1e-12


def test_random_chi_starts_and_stays_periodic():
    """perturbation = 'random' on a periodic layer is of period W (the free layer's is not), and
    a run from it (unstructured triangles, D0 = 1, the seam's facet term left out) keeps the
    pairs tied."""
    W, ell = 0.3, 0.1
    ends = [layer.random_field(np.array([0.0, W]), W, ell, 3, periodic) for periodic in (True,
                                                                                       False)]
    assert abs(ends[0][1] - ends[0][0]) <= 1e-12 and abs(ends[1][1] - ends[1][0]) > 1e-3
    scn = dataclasses.replace(scenario.load("layer-2d"), kind="elastic-layer").with_options(
        W=W, nx=0, h_min=2.5e-2, h_max=8e-2, end_strain=0.14, ends="periodic",
        perturbation="random", amplitude=0.3, correlation_length=ell, seed=3)
    prob = ElasticLayerProblem(scn)
    assert _slave_gap(prob) == 0.0
    series, _ = simulate(scn, prob)
    assert series["mean_gdot_pl"][-1] > 0                                   # flowing
    assert _slave_gap(prob) <= 1e-12


def test_periodic_jacobian_matches_finite_differences():
    """The transformed system (slave rows u_s - u_m, master rows both halves' equations) at a
    state with tau varying in x and y: its Jacobian T J T^t + C/dt against central differences
    of its residual along every periodic direction (the columns of T^t: each master moved with
    its slave, every other unknown alone), the slave unknowns in the slave rows only; and its
    kept part for a new h (M = T - h K) equals a fresh evaluation at that h."""
    P = Params(D0=1e8)
    mesh = compat.rectangle_mesh(COMM, 0.0, -1.0, 0.3, 1.0, 3, 6)
    fm = ElasticForms(P, mesh, gdot=0.1, L=1.0, ends="periodic")
    solver = BorderedSolver(fm, NewtonOptions(rtol=1e-10, max_it=30, linear_solver="lu"))
    _jacobian_state(fm, P)
    x0 = solver.pack()
    r0, J = solver.evaluate(x0)
    N = J.shape[0]
    slaves, masters = fm.pairs
    assert len(slaves) == 2 * 7 + 5            # chi, a: 7 nodes each; w: 5 (not driven)
    Tt = np.eye(N)
    Tt[slaves, slaves] = 0.0
    Tt[slaves, masters] = 1.0
    Jfd = np.empty_like(J)
    for j in range(N):
        col = []
        for sign in (+1, -1):
            x = x0.copy()
            x += sign * 1e-6 * Tt[:, j]
            col.append(solver.evaluate(x)[0])
        Jfd[:, j] = (col[0] - col[1]) / 2e-6
    np.testing.assert_array_equal(J[slaves, slaves], 1.0)
    np.testing.assert_array_equal(J[slaves, masters], -1.0)
    others = np.setdiff1d(np.arange(N), slaves)
    assert not J[np.ix_(others, slaves)].any()
    err = np.abs(J @ Tt - Jfd).max()
    assert err <= 1e-5 * np.abs(J).max(), err
    # the kept Jacobian rebuilt for h = 5e-3 against the fresh one there
    solver.evaluate(x0)                    # K at h = 2e-3
    solver._matrix_for_kept_jacobian(5e-3)
    kept = solver._vals.copy()
    compat.set_constant(fm.dt, 5e-3)
    solver.evaluate(x0)
    assert np.abs(kept - solver._vals).max() <= 1e-12 * np.abs(kept).max()


def test_bad_periodic_options_raise():
    base = scenario.load("elastic-weak-spot")
    with pytest.raises(ParameterError, match="ends = 'wrap': expected one of free, periodic"):
        base.with_options(ends="wrap")
    with pytest.raises(ParameterError, match="ends = 'periodic': only for kind 'elastic-layer'"):
        scenario.load("layer-2d").with_options(ends="periodic")
    with pytest.raises(ParameterError, match="ends = 'periodic': only for kind 'elastic-layer'"):
        scenario.load("disorder-limited").with_options(ends="periodic")
    cosine = dict(ends="periodic", perturbation="cosine", amplitude=0.5)
    with pytest.raises(ParameterError, match="must fit the layer"):
        base.with_options(W=4.0, wavenumber=1.0, **cosine)
    base.with_options(W=4.0, wavenumber=3 * math.pi / 2, **cosine)     # 3 periods: fine
    mesh = compat.rectangle_mesh(COMM, 0.0, -1.0, 0.3, 1.0, 3, 6)
    with pytest.raises(ParameterError, match="ends = 'closed': expected 'free' or 'periodic'"):
        ElasticForms(Params(), mesh, gdot=0.1, L=1.0, ends="closed")
    # a node of x = W moved off its partner's y: not a periodic mesh
    x = mesh.geometry.x
    x[(np.abs(x[:, 0] - 0.3) < 1e-12) & (np.abs(x[:, 1] - 1 / 3) < 1e-9), 1] += 0.05
    with pytest.raises(ParameterError, match="do not match those on x = 0"):
        ElasticForms(Params(), mesh, gdot=0.1, L=1.0, ends="periodic")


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
        W=2.0, nx=0, h_min=0.1, h_max=0.3, end_strain=0.14, linear_solver=solver,
        fixed_dt=True, integrator="bdf2", dt_initial_strain=1e-3, ends="periodic",
        perturbation="random", amplitude=0.3, correlation_length=0.3, seed=3)
    prob = ElasticLayerProblem(scn, comm=MPI.COMM_WORLD)
    # the pairs whose slave and master are owned by different ranks
    starts = np.array(MPI.COMM_WORLD.allgather(prob.solver.f0))
    slaves, masters = prob.forms.pairs
    across = int(np.sum(np.searchsorted(starts, slaves, side="right")
                        != np.searchsorted(starts, masters, side="right")))
    series, _ = simulate(scn, prob)
    prof = prob.profile()
    if MPI.COMM_WORLD.rank == 0:
        np.savez(out, t=series["time"], across=across,
                 **{k: series[k] for k in prob.series_columns},
                 **{"profile_" + k: v for k, v in prof.items()})
''')


@pytest.mark.mpi
@pytest.mark.parametrize("solver", ["lu", "krylov"])
def test_periodic_two_ranks_agree_with_one(tmp_path, solver):
    """The pairs found across ranks (a layer W = 2 L, so that the partition cuts it across x
    and pairs span the ranks): 1 and 2 ranks give the same series and profiles to 1e-8 (as
    tests/test_elastic_mpi.py for free ends)."""
    serial, par = (mpirun_npz(n, tmp_path, SCRIPT, "periodic_run", solver) for n in (1, 2))
    assert par["across"] > 0 and len(serial["t"]) == len(par["t"])
    assert serial["mean_gdot_pl"][-1] > 0
    for key in ("stress", "chi_center", "a_center", "gdot_pl_center", "mean_gdot_pl",
                "plastic_work", "fracture_energy", "elastic_energy", "boundary_work"):
        ref = np.abs(serial[key]).max()
        assert np.abs(par[key] - serial[key]).max() <= 1e-8 * ref, key
    for key in ("chi", "a", "gdot_pl", "tau_norm"):
        s, p = serial["profile_" + key], par["profile_" + key]
        assert np.abs(p - s).max() <= 1e-8 * np.abs(s).max(), key
