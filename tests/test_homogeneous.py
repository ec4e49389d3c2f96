"""The homogeneous (0-D) scenario against analytic limits and its own convergence."""
import math

import numpy as np
import pytest

from fem_gouge import laws, load, simulate
from fem_gouge.problem import A_ROUNDOFF


def test_elastic_loading_is_exact_below_yield():
    scn = load("homogeneous-slow").with_options(end_strain=0.12)   # s stays below s0
    series, _ = simulate(scn)
    P, g = scn.params, scn.loading.gdot
    expected = scn.loading.s_init + P.G * g * series["time"]
    assert series["stress"].max() < P.s0
    np.testing.assert_allclose(series["stress"], expected, rtol=1e-12, atol=1e-9)
    assert np.all(series["gdot_pl"] == 0.0)


@pytest.mark.parametrize("name, end_strain", [("homogeneous-slow", 2.0), ("homogeneous-fast", 6.0)])
def test_steady_flow_stress_without_breakage_matches_closed_form(name, end_strain):
    scn = load(name).with_options(kappa0=0.0, end_strain=end_strain, dt_max_strain=2e-2)
    series, _ = simulate(scn)
    expected = laws.steady_flow_stress_no_breakage(scn.params, scn.loading.gdot)
    assert series["stress"][-1] == pytest.approx(expected, rel=1e-6)
    assert series["chi"][-1] == pytest.approx(scn.params.chi_hat0, rel=1e-9)


def test_grain_size_is_not_an_unknown_without_breakage():
    scn = load("homogeneous-fast").with_options(kappa0=0.0, end_strain=0.5)
    series, stepper = simulate(scn)
    assert stepper.problem.state().size == 2          # (s, chi): a is not carried
    assert np.all(series["a"] == scn.params.a0)
    assert series["fracture_energy"][-1] == 0.0


@pytest.mark.parametrize("name", ["homogeneous-slow", "homogeneous-fast"])
def test_fracture_energy_is_the_surface_energy(name):
    """(The first law: tests/test_energy.py.)"""
    scn = load(name).with_options(end_strain=0.6)
    s, _ = simulate(scn)
    P = scn.params
    # the fracture energy integrates to the new surface energy gamma_G (1/a - 1/a0) (eq:U_G);
    # only the time discretisation separates the two
    surface = P.gamma_G * (1.0 / s["a"][-1] - 1.0 / P.a0)
    assert s["fracture_energy"][-1] == pytest.approx(surface, rel=1e-3)
    assert s["fracture_energy"][-1] > 0 and s["compaction_work"][-1] < 0   # compaction (Sec. VIII)
    assert np.all(np.diff(s["a"]) <= A_ROUNDOFF * s["a"][:-1])   # non-increasing (eq:adot3)


@pytest.mark.parametrize("name", ["homogeneous-slow", "homogeneous-fast"])
def test_default_tolerance_is_converged(name):
    """Halving rtol changes the stress by < 1e-3 (of the peak stress) anywhere on the curve,
    including the grain-splitting burst after the peak."""
    scn = load(name)
    coarse, _ = simulate(scn)
    fine, _ = simulate(scn.with_options(rtol=scn.solver.rtol / 2))
    on_coarse = np.interp(coarse["strain"], fine["strain"], fine["stress"])
    change = np.max(abs(coarse["stress"] - on_coarse)) / coarse["stress"].max()
    assert change < 1e-3


def _final_stress(integrator, n_steps, end_strain=0.32):
    scn = load("homogeneous-fast").with_options(integrator=integrator, fixed_dt=True,
                                                end_strain=end_strain,
                                                dt_initial_strain=end_strain / n_steps,
                                                dt_max_strain=end_strain / n_steps)
    series, stepper = simulate(scn)
    assert stepper.state.steps == n_steps
    return series["stress"][-1]


@pytest.mark.parametrize("integrator, order", [("euler", 1.0), ("bdf2", 2.0)])
def test_observed_order_in_dt(integrator, order):
    """Fixed steps through yield, the peak and the burst; observed order from three step sizes."""
    s1, s2, s3 = (_final_stress(integrator, n) for n in (2000, 4000, 8000))
    observed = math.log2(abs(s1 - s2) / abs(s2 - s3))
    assert observed == pytest.approx(order, abs=0.15)
