"""The 'krylov' solver of the elastic layer (fem_gouge.solver: PCFIELDSPLIT Schur over
(rest, w), BoomerAMG on the softened elastic operator S_p): on a layer with a band across it
(the x-invariant extension of a 1-D band past the peak, unstructured triangles) a backward
Euler step needs few Krylov iterations per Newton iteration and gives LU's step.  BoomerAMG on
the whole mixed matrix (the solver before the split) did not converge there: 1000 iterations
(ksp_max_it) and DIVERGED_LINEAR_SOLVE.  1 vs 2 ranks with Krylov: tests/test_elastic_mpi.py."""
import dataclasses

import numpy as np
import pytest

from fem_gouge import compat, scenario
from fem_gouge.band import BandProblem
from fem_gouge.elastic import ElasticLayerProblem
from fem_gouge.runner import simulate
from fem_gouge.verification.elastic_states import banded_state

STRAIN = 0.19          # past the peak (17 MPa): the band carries the flow, stress ~15.1 MPa
STEP = 1e-3            # the backward Euler step (strain)
MODULATION = 0.1   # relative, of chi - chibar along x
MAX_KRYLOV = 12        # per Newton iteration; measured 8.8, 8.25, 7.2 over three steps


@pytest.fixture(scope="module")
def band():
    scn = scenario.load("disorder-limited").with_options(h_min=2e-2, h_max=1e-1,
                                                         end_strain=STRAIN)
    prob = BandProblem(scn)
    simulate(scn, prob)
    return scn, prob.profile(), prob.stress


def _layer(band, solver):
    scn, profile, stress = band
    scn = dataclasses.replace(scn, kind="elastic-layer").with_options(
        W=0.5, nx=0, h_min=0.05, h_max=0.2, fine_width=0.3, linear_solver=solver)
    prob = ElasticLayerProblem(scn)
    state = banded_state(prob, profile, stress)
    # the band's compactivity modulated along x, so that tau turns away from y in the step
    Q, chi, chibar = prob.forms.Q, state[prob.blocks["chi"]], scn.initial.chibar
    x = compat.dof_coordinates(Q)[:compat.owned_nodes(Q), 0]
    chi[:] = chibar + (chi - chibar) * (1 + MODULATION * np.cos(2 * np.pi * x / scn.mesh.W))
    prob.set_state(state)
    return prob


def _steps(prob, n):
    """n backward Euler steps of STEP, plain Newton to newton_rtol: (newton, krylov) per step."""
    sol, out = prob.solver, []
    h = STEP / prob.scn.loading.gdot
    for _ in range(n):
        its0, lin0 = sol.total_its, sol.total_linear
        ok, _, reason = prob.try_step(0.0, h)
        assert ok, reason
        prob.accept(h)
        out.append((sol.total_its - its0, sol.total_linear - lin0))
    return out


def test_krylov_on_a_banded_layer_is_few_iterations_and_lu_s_step(band):
    _, profile, stress = band
    assert profile["gdot_pl"].max() > 10 * profile["gdot_pl"][0]     # a band, flowing
    lu, kry = _layer(band, "lu"), _layer(band, "krylov")
    assert lu.stress == pytest.approx(stress, rel=1e-3)               # in equilibrium
    n_lu, n_kry = _steps(lu, 3), _steps(kry, 3)
    print("(Newton, Krylov) per step: LU", n_lu, "Krylov", n_kry)
    assert [n for n, _ in n_kry] == [n for n, _ in n_lu]              # the same Newton path
    for newton, krylov in n_kry:
        assert krylov <= MAX_KRYLOV * newton, n_kry
    splits = kry.solver.index_sets()
    assert list(splits) == ["rest", "w"]
    assert splits["w"].getSize() == len(kry.forms.owned("w"))
    assert splits["rest"].getSize() + splits["w"].getSize() == kry.solver.N
    u_lu, u_kry = lu.state(), kry.state()
    for name, blk in lu.blocks.items():
        ref = np.abs(u_lu[blk]).max()
        assert np.abs(u_kry[blk] - u_lu[blk]).max() <= 1e-8 * ref, name
    assert kry.stress == pytest.approx(lu.stress, rel=1e-10)
