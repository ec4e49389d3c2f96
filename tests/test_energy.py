"""The energy budget of Sec. VIII against its explanation (issue 15, item 1).

Heat has its own law (eq:Q with the K of the chi equation), so the first law does not close by
construction: its residual plastic_work - fracture_energy - compaction_work - heat must be
-p eps_Z Delta<Lambda> (the Lambda-dot term of eq:V that eq:Xdot2 drops), minus the work of the
diffusion term in a band, up to the time-integration error, which shrinks at second order (the
trapezoidal rule) as the steps do.  Delta<Lambda> comes from the states alone, not from any
rate: a wrong energy rate moves the residual away from it.
"""
import numpy as np
import pytest

from fem_gouge import energy, laws, load, runner, simulate


def homogeneous(name, **options):
    scn = load(name).with_options(**options)
    series, _ = simulate(scn)
    Lam = laws.Lambda(scn.params, series["chi"])
    return scn, series, energy.predicted_residual(scn.params, Lam, Lam[0])


def band_end(name, **options):
    """A band run's last series row and its predicted residual, <Lambda> by the trapezoidal rule
    over the nodes (the vertex rule of the band's own means, on P1 intervals)."""
    scn = load(name).with_options(**dict(dict(profiles=(), output_strains=(), plots=False),
                                         **options))
    problem = runner.build_problem(scn)

    def mean_Lambda():
        p = problem.profile()
        return np.trapz(p["Lambda"], p["y"]) / (p["y"][-1] - p["y"][0])

    start = mean_Lambda()
    series, stepper = runner.simulate(scn, problem=problem)
    last = {c: v[-1] for c, v in series.items()}
    return last, energy.predicted_residual(scn.params, mean_Lambda(), start,
                                           last["diffusion_work"]), stepper.state.steps


@pytest.mark.parametrize("name", ["homogeneous-slow", "homogeneous-fast"])
def test_homogeneous_residual_is_the_dropped_Lambda_term(name):
    scn, s, predicted = homogeneous(name, end_strain=0.6)
    R = s["first_law_residual"]
    np.testing.assert_array_equal(R, energy.residual(s))
    # measured: -6.0 kJ/m^3 after the peak (chi -> chi_hat0: p eps_Z 2 exp(-1/0.12)), off by
    # 2.7-2.8 J/m^3 at the default rtol 1e-6
    assert predicted[-1] == pytest.approx(-6.0e3, rel=2e-2)
    np.testing.assert_allclose(R, predicted, rtol=0, atol=1e-3 * abs(predicted[-1]))
    # the residual is the Lambda term, nothing of the plastic work: heat ~ 99 % of it
    assert abs(R[-1]) < 1e-3 * s["plastic_work"][-1]


def test_homogeneous_residual_error_is_second_order():
    """BDF2 steps h ~ rtol^(1/3): a time-integration error ~ h^2 drops 10^(4/3) = 21x over two
    decades of rtol (measured 18x: 3.5 -> 0.19 J/m^3); a first-order one would drop 4.6x."""
    errors = []
    for rtol in (1e-4, 1e-6):
        _, s, predicted = homogeneous("homogeneous-fast", end_strain=0.5, integrator="bdf2",
                                      rtol=rtol)
        errors.append(np.abs(s["first_law_residual"] - predicted).max())
    assert errors[1] < errors[0] / 10, errors


def test_band_residual_is_the_Lambda_term_and_the_diffusion_work():
    """Disorder-limited band to strain 0.3 at D0 = 1e5, where the diffusion term of eq:Xdot3 adds
    ~740 J/m^3, more than the Lambda term (~850): the residual is their sum to the time
    integration (measured 5.7 J/m^3).  At the paper's D0 = 1 the diffusion adds 7e-3 J/m^3
    (D0 = 1 against 0 at rtol 2e-6); the column then holds the Newton error of the steps'
    dchi/dt, -0.94 J/m^3 at the default rtol 2e-4."""
    last, predicted, _ = band_end("disorder-limited", end_strain=0.3, D0=1e5)
    assert last["diffusion_work"] > 500.0
    assert last["first_law_residual"] == pytest.approx(predicted, rel=2e-2)
    paper, predicted_paper, _ = band_end("disorder-limited", end_strain=0.3)
    assert abs(paper["diffusion_work"]) < 2.0
    assert paper["first_law_residual"] == pytest.approx(predicted_paper, rel=2e-2)
    assert paper["first_law_residual"] < -600.0          # -p eps_Z Delta<Lambda> ~ -663 J/m^3


def test_band_residual_error_is_second_order():
    """As in 0-D, for the band (BDF2, rtol 1e-4 -> 1e-6: measured 1.4 -> 0.03 J/m^3)."""
    errors = []
    for rtol in (1e-4, 1e-6):
        last, predicted, _ = band_end("disorder-limited", end_strain=0.3, integrator="bdf2",
                                      rtol=rtol)
        errors.append(abs(last["first_law_residual"] - predicted))
    assert errors[1] < errors[0] / 10, errors


def test_budget_totals_and_residual_are_resumable():
    """checkpoint_state/restore_state carry the totals; the residual is derived from them, and
    a checkpoint of another budget is refused."""
    b = energy.EnergyBudget(energy.BAND_INTEGRATED)
    b.add_steps(np.array([1.0, 2.0]), {n: np.array([1.0, 3.0]) * (i + 1)
                                        for i, n in enumerate(energy.BAND_INTEGRATED)})
    c = energy.EnergyBudget(energy.BAND_INTEGRATED)
    c.restore_state(b.checkpoint_state())
    assert c.as_dict() == b.as_dict()
    assert set(b.as_dict()) == set(energy.BAND_ENERGY_COLUMNS)
    assert b.as_dict()["first_law_residual"] == pytest.approx((1 - 2 - 3 - 4) * 4.5)
    with pytest.raises(ValueError, match="checkpoint holds 5 energies"):
        energy.EnergyBudget().restore_state(b.checkpoint_state())
