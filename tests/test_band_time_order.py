"""Observed order in dt of the band solver with fixed steps through the stress peak and the
grain-splitting burst: 1 for backward Euler, 2 for BDF2."""
import math

import pytest

from fem_gouge import load, simulate

END = 0.17          # past the stress peak (0.155) and into the burst


def _final(integrator, n_steps):
    scn = load("disorder-limited").with_options(
        integrator=integrator, fixed_dt=True, end_strain=END, dt_initial_strain=END / n_steps,
        dt_max_strain=END / n_steps, h_min=0.05, h_max=0.2, profiles=(), output_strains=())
    series, stepper = simulate(scn)
    assert stepper.state.steps == n_steps
    return series["stress"][-1], series["a_center"][-1]


@pytest.mark.parametrize("integrator, order, steps", [("euler", 1.0, (1000, 2000, 4000)),
                                                      ("bdf2", 2.0, (2000, 4000, 8000))])
def test_observed_order_in_dt(integrator, order, steps):
    """(BDF2 needs finer steps to be asymptotic in a(0): 2.23 from 1000 steps, 2.04 from 2000.)"""
    runs = [_final(integrator, n) for n in steps]
    for k, name in enumerate(("stress", "a_center")):
        v1, v2, v3 = (r[k] for r in runs)
        observed = math.log2(abs(v1 - v2) / abs(v2 - v3))
        assert observed == pytest.approx(order, abs=0.2), name
