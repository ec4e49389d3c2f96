"""Hard cases, fast versions (issue 4): extreme loading rates, initial disorder, perturbation
sharpness, breakage, diffusion, very coarse meshes and a huge first step, each on a coarse mesh
past the stress peak.  Every run must complete with chi > 0, 0 < a <= a0, a non-increasing at
every node, finite fields and the first-law residual its prediction to the time-integration
error (fem_gouge.verification.robustness), or stop with a runner.SolverError that says what
failed and at which strain.  The slow versions (finer meshes,
larger strains, both band scenarios) are in benchmarks/hard_cases.py."""
import math

import meshio
import numpy as np
import pytest

from fem_gouge import output, runner, scenario
from fem_gouge.verification.robustness import (check_first_law, check_series, check_step,
                                                checked_run, hard_cases)

COARSE = dict(end_strain=0.25, profiles=(), output_strains=(), plots=False, h_min=0.05,
              h_max=0.2, rtol=1e-4)

CASES = hard_cases(COARSE["end_strain"], coarsest=1.0)   # 1 m cells: 2 cells in all
# the transient closure yields later, near 2 s0 (docs/model.md): its runs go past that peak
TRANSIENT_END = 0.4
CASES_TRANSIENT = hard_cases(TRANSIENT_END, coarsest=1.0)
# known limitation: at chibar = 0.04 the transient closure's delayed yield (~30 MPa with
# Lambda ~ 1e-11) is a burst the stepper does not get through; it stops cleanly, saying where
STOPS = {("chibar=0.04", "transient"): "failed at strain 0.27"}


def scn_of(**options):
    return scenario.load("disorder-limited").with_options(**dict(COARSE, **options))


@pytest.mark.parametrize("closure", ["quasi-stationary", "transient"])
@pytest.mark.parametrize("case", list(CASES))
def test_hard_case_completes_with_invariants(case, closure):
    end = COARSE["end_strain"] if closure == "quasi-stationary" else TRANSIENT_END
    cases = CASES if closure == "quasi-stationary" else CASES_TRANSIENT
    out = checked_run(scn_of(**dict(cases[case], end_strain=end), closure=closure))
    if (case, closure) in STOPS:
        assert out.status == "stopped" and STOPS[case, closure] in out.message, out.message
        assert out.violations == []
        return
    assert out.status == "complete", out.message
    assert out.violations == []
    assert math.isclose(out.end_strain, end, rel_tol=1e-12)
    assert 0 < out.final["a_center"] <= scenario.load("disorder-limited").params.a0


def test_impossible_step_floor_stops_with_a_clear_error():
    out = checked_run(scn_of(dt_min=1.0))     # the first step (1e-3 s) is below the floor
    assert out.status == "stopped"
    assert "at strain 0" in out.message and "dt_min" in out.message
    assert out.violations == []


def test_newton_failure_at_fixed_step_names_the_strain():
    """A fixed step (strain 5e-3) too long for the stress peak with strong breakage: Newton fails
    there, and the run stops and says where and why, instead of writing a wrong state."""
    out = checked_run(scn_of(fixed_dt=True, dt_initial_strain=5e-3, kappa0=1.0))
    assert out.status == "stopped"
    assert "failed at strain 0.1" in out.message and "Newton did not converge" in out.message
    assert 0.1 < out.end_strain < 0.2
    assert out.violations == []


def test_checks_detect_violations():
    """The checker itself: a growing a, a <= 0, chi <= 0, NaN and a first-law residual off
    its prediction."""
    y = np.array([-1.0, 0.0, 1.0])
    good = dict(y=y, chi=np.full(3, 0.06), a=np.full(3, 1e-4), gdot_pl=np.zeros(3))
    assert check_step(good, np.full(3, 1e-4), 1e-4, "") == []
    grown = dict(good, a=np.array([1e-4, 0.9e-4, 1e-4]))
    assert any("a increased" in v for v in check_step(grown, np.full(3, 0.8e-4), 1e-4, ""))
    assert any("chi <= 0" in v for v in check_step(dict(good, chi=-good["chi"]), None, 1e-4, ""))
    assert any("outside" in v for v in check_step(dict(good, a=2 * good["a"]), None, 1e-4, ""))
    assert any("non-finite" in v for v in check_step(dict(good, gdot_pl=np.full(3, np.nan)),
                                                    None, 1e-4, ""))
    # where and how much: the y of the worst increase, and minima over the finite nodes only
    assert check_step(grown, np.array([1e-4, 0.8e-4, 1e-4]), 1e-4, "at strain 0.1") == [
        "a increased at strain 0.1 at y = 0 (by 1.25e-01 relative)"]
    assert check_step(dict(good, chi=np.array([np.nan, -0.06, 0.06])), None, 1e-4, "") == [
        "non-finite chi ", "chi <= 0  (min -0.06)"]
    assert check_series(dict(stress=np.array([1.0, np.inf]))) == ["non-finite series column stress"]
    # the first-law residual against -p eps_Z Delta<Lambda> - diffusion work: here
    # -12.5e6 * 1e-4 - 10 = -1260 J/m^3, allowed 0.5 * 1260 + 1e-5 * 1e6 = 640
    P = scenario.load("disorder-limited").params
    row = dict(plastic_work=1e6, diffusion_work=10.0, strain=0.05)
    assert check_first_law(P, dict(row, first_law_residual=-1260.0), 1e-4, 0.0, "") == []
    assert check_first_law(P, dict(row, first_law_residual=-1260.0 + 630.0), 1e-4, 0.0, "") == []
    assert check_first_law(P, dict(row, first_law_residual=-1260.0 - 650.0), 1e-4, 0.0,
                           "at strain 0.2") == [
        "first-law residual -1910 J/m^3 at strain 0.2, the model's -1260 (allowed difference 640)"]
    assert check_first_law(P, dict(row, first_law_residual=np.nan), 1e-4, 0.0, "") != []
    # a residual that ignores the Lambda term (a closed budget) fails
    assert check_first_law(P, dict(row, first_law_residual=0.0), 1e-4, 0.0, "") != []
    # at the onset of flow (3 J/m^3 of plastic work at strain 0.27) the work scale is s0 x strain:
    # allowed 0.5 * 0.0026 + 1e-5 * s0 * 0.27 = 41 J/m^3 (the transient chibar = 0.09 hard case)
    onset = dict(plastic_work=3.1, diffusion_work=0.0, strain=0.27)
    Lam = 0.0026 / (P.p * P.eps_Z)
    assert check_first_law(P, dict(onset, first_law_residual=0.02), Lam, 0.0, "") == []
    assert check_first_law(P, dict(onset, first_law_residual=50.0), Lam, 0.0, "") != []
    # the transient closure's profiles (an m column): Lambda > 0 and m finite are checked too
    stz = dict(good, Lambda=np.full(3, 1e-8), m=np.full(3, 0.9))
    assert check_step(stz, None, 1e-4, "") == []
    assert check_step(dict(stz, Lambda=np.array([1e-8, -1e-9, 1e-8])), None, 1e-4, "") == [
        "Lambda <= 0  (min -1e-09)"]
    assert check_step(dict(stz, m=np.array([0.9, np.nan, 0.9])), None, 1e-4, "") == [
        "non-finite m "]


def test_outputs_of_a_hard_case_are_finite(tmp_path):
    """All files of a strongly breaking run (kappa0 = 1): series, profiles and XDMF fields."""
    scn = scn_of(kappa0=1.0, profiles=(0.2, 0.25), output_strains=(0.2, 0.25), output_every=20)
    runner.run(scn, out=tmp_path / "run", quiet=True)
    series = output.read_series(tmp_path / "run" / "series.csv")
    assert all(np.all(np.isfinite(v)) for v in series.values())
    profiles = sorted((tmp_path / "run" / "profiles").glob("*.csv"))
    assert len(profiles) == 2
    for p in profiles:
        data = np.loadtxt(p, delimiter=",", skiprows=1)
        assert np.all(np.isfinite(data))
    with meshio.xdmf.TimeSeriesReader(str(tmp_path / "run" / "fields.xdmf")) as r:
        r.read_points_cells()
        assert r.num_steps >= 3
        for k in range(r.num_steps):
            _, data, _ = r.read_data(k)
            assert all(np.all(np.isfinite(v)) for v in data.values())


def test_profile_writer_refuses_non_finite_values(tmp_path):
    prof = dict(y=np.array([0.0, 1.0]), chi=np.array([0.06, np.nan]))
    with pytest.raises(FloatingPointError, match="chi"):
        output.write_profile(tmp_path, 0.1, prof)
    assert not (tmp_path / "strain_0.1.csv").exists()
