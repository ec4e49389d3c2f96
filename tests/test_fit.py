"""Calibration (fem_gouge.calibrate, `fem-gouge fit`): a deterministic synthetic round trip, the
covariance checked against the chi-square surface, the refusals (bad data files, no data in
the flow regime, a parameter the model does not depend on) and the command's files.  All on the
homogeneous scenario (a model run ~0.2 s); ~30 s in all on 2 cores."""
import json

import numpy as np
import pytest

from fem_gouge import calibrate, runner
from fem_gouge.params import ParameterError

END = 0.5
TRUTH = {"kappa0": 0.15, "c0": 0.012}
START = {"kappa0": 0.1, "c0": 0.01}
NOISE = {"stress": 0.2e6, "grain_size": "3%"}


def truth_scenario(**changes):
    return runner.resolve("homogeneous-fast", {"end_strain": END, **TRUTH, **changes})


@pytest.fixture(scope="module")
def data():
    return calibrate.synthetic_data(truth_scenario(), np.linspace(0.0, END, 51), NOISE, seed=3,
                                    every={"grain_size": 5}, comments=["SYNTHETIC test data"])


@pytest.fixture(scope="module")
def fitted(data):
    scn = truth_scenario(**START)
    return scn, calibrate.fit(scn, data, list(TRUTH))


def test_round_trip_recovers_the_true_values_within_two_standard_errors(fitted):
    _, result = fitted
    assert result.names == list(TRUTH) and result.absolute and not result.not_identifiable
    assert result.at_bound == []
    for name, value, err in zip(result.names, result.values, result.stderr):
        assert abs(value - TRUTH[name]) <= 2 * err, (name, value, err)
        assert 0 < err < 0.05 * TRUTH[name]         # the data do determine them
    assert 0.6 < result.chi2 / result.dof < 1.4     # the noise is the data's stated sigma
    assert np.allclose(np.diag(result.correlation), 1.0)
    assert abs(result.correlation[0, 1]) < 1


def test_standard_errors_match_the_chi_square_surface(fitted, data):
    """Moving parameter i by one standard error, the others along their regression on it
    (cov[:, i] / stderr_i), raises chi2 by 1 for a model linear over that step: the covariance
    is checked against independent model runs, not against the Jacobian it came from."""
    scn, result = fitted
    res = calibrate.Residuals(scn, data, calibrate.free_parameters(scn, result.names))
    r0 = res(result.values)
    chi2_min = float(r0 @ r0)
    assert chi2_min == pytest.approx(result.chi2, rel=1e-9)
    cov = result.correlation * np.outer(result.stderr, result.stderr)
    for i in range(len(result.names)):
        for sign in (1, -1):
            r = res(result.values + sign * cov[:, i] / result.stderr[i])
            assert float(r @ r) - chi2_min == pytest.approx(1.0, abs=0.15), (i, sign)


def test_residuals_are_weighted_and_divided_by_each_points_sigma():
    d = calibrate.Data(np.array([0.0, 0.1, 0.2]),
                       {"stress": np.array([1.0, 2.0, 3.0]),
                        "grain_size": np.array([1e-4, np.nan, 5e-5])},
                       {"stress": np.array([1.0, 2.0, 4.0])})
    scn = truth_scenario()
    res = calibrate.Residuals(scn, d, calibrate.free_parameters(scn, ["c0"]),
                              weights={"stress": 3.0})
    r = res.of_curves({"stress": np.array([2.0, 2.0, 2.0]),
                       "grain_size": np.array([1e-4, 0.0, 1e-4])})
    rms = np.sqrt((1e-8 + 2.5e-9) / 2)          # grain size: no sigma, scaled by its data's RMS
    assert np.allclose(r, [3.0, 0.0, -0.75, 0.0, 5e-5 / rms], rtol=1e-14, atol=0)
    assert not res.absolute


def test_stated_uncertainties_are_absolute_and_missing_ones_take_the_scatter(data):
    """Stress alone, c0 free: doubling the stated sigmas doubles the standard error (absolute:
    no rescaling by the reduced chi-square); without sigmas the standard error is the one with
    sigmas times sqrt(chi2/dof) (the scatter taken as the noise)."""
    scn = truth_scenario(c0=0.0115)
    stress, sigma = data.values["stress"], data.sigma["stress"]

    def fit(sig):
        d = calibrate.Data(data.strain, {"stress": stress}, {} if sig is None else {"stress": sig})
        return calibrate.fit(scn, d, ["c0"])
    given, doubled, none = fit(sigma), fit(2 * sigma), fit(None)
    assert given.absolute and doubled.absolute and not none.absolute
    assert doubled.stderr[0] == pytest.approx(2 * given.stderr[0], rel=1e-3)
    assert none.stderr[0] == pytest.approx(
        given.stderr[0] * np.sqrt(given.chi2 / given.dof), rel=1e-2)


def test_a_model_run_that_fails_is_a_fit_error_naming_the_values(data):
    scn = truth_scenario(dt_min=1e-3)        # the first step (1e-5 s) is below the floor
    with pytest.raises(calibrate.FitError, match=r"^at kappa0 = 0\.15, c0 = 0\.012: the model "
                                                 r"fails: .*fell below dt_min"):
        calibrate.fit(scn, data, ["kappa0", "c0"])


def test_no_data_in_the_flow_regime_is_refused(data):
    scn = truth_scenario(**START)
    elastic = calibrate.Data(data.strain[:10], {"stress": data.values["stress"][:10]},
                             {"stress": data.sigma["stress"][:10]})
    with pytest.raises(calibrate.FitError, match="no data in the flow regime: .* does not flow"):
        calibrate.fit(scn, elastic, ["kappa0", "c0"])


def test_a_parameter_the_model_does_not_depend_on_is_not_identifiable(data):
    # D0 is the diffusion number: a homogeneous run does not depend on it at all
    with pytest.raises(calibrate.FitError, match=r"not identifiable: singular value 0 .*"
                                                 r"\+1\.000 ln\(D0\) not at all"):
        calibrate.fit(truth_scenario(**START), data, ["kappa0", "D0"])


def test_a_poorly_determined_combination_is_reported(data):
    # with the threshold at 0.1 % relative the fitted c0 (~0.3 %) is reported as not identifiable
    result = calibrate.fit(truth_scenario(), data, ["c0"], max_rel_error=1e-3)
    assert result.not_identifiable and "ln(c0) only to +-" in result.not_identifiable[0]


def write(tmp_path, text, name="d.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, message", [
    ("strain,sigma\n0,1\n", "unknown column(s) 'sigma'"),
    ("strain,grain_size\n0,1\n", "missing column(s) stress"),
    ("# only comments\n", "no header row"),
    ("strain,stress\n", "no data rows"),
    ("strain,stress\n0,1\n0.2,2\n0.1,3\n", "strain must increase strictly; line 4 (0.1) follows 0.2"),
    ("strain,stress\n0,1\n0.1,2\n0.1,3\n", "strain must increase strictly; line 4 (0.1) follows 0.1"),
    ("# c\nstrain,stress\n0,1\n0.1,nan\n", "line 4, column stress: 'nan' is not a finite number"),
    ("strain,stress\n0,1\n0.1,\n", "line 3, column stress: '' is not a finite number"),
    ("strain,stress,grain_size\n0,1,x\n", "line 2, column grain_size: 'x' is not a finite number "
                                          "(leave the cell empty"),
    ("strain,stress\n0,1,2\n", "line 2 has 3 values, the header 2"),
    ("strain,stress,stress_sigma\n0,1,0\n", "line 2, column stress_sigma: every measured stress "
                                            "needs an uncertainty > 0"),
    ("strain,stress,grain_size_sigma\n0,1,1\n", "column grain_size_sigma without grain_size"),
    ("strain,stress\n-0.1,1\n", "negative strain"),
])
def test_bad_data_files_are_refused_naming_line_and_column(tmp_path, text, message):
    with pytest.raises(ParameterError) as info:
        calibrate.load_data(write(tmp_path, text))
    assert message in str(info.value)


def test_optional_cells_may_be_empty_and_data_must_fit_the_scenario(tmp_path):
    d = calibrate.load_data(write(tmp_path, "strain,stress,grain_size\n0,1,1e-4\n0.5,2,\n0.7,3,5e-5\n"))
    assert np.isnan(d.values["grain_size"][1]) and d.count() == 5
    with pytest.raises(ParameterError, match="reach strain 0.7, beyond the scenario's end_strain = 0.5"):
        calibrate.check_data(d, truth_scenario())
    with pytest.raises(ParameterError, match="grain_size data need a homogeneous scenario"):
        calibrate.check_data(d, runner.resolve("disorder-limited", {"end_strain": 1.0}))


@pytest.mark.parametrize("names, bounds, message", [
    (["rtol"], {}, "--free rtol: not a fittable parameter"),
    ([], {}, "name at least one parameter"),
    (["c0", "c0"], {}, "named twice"),
    (["kappa0"], {"kappa0": (0.2, 0.5)}, "start value 0.15 is not inside its bounds [0.2, 0.5]"),
    (["kappa0"], {"kappa0": (0.0, 2.0)}, "expected lo < hi within kappa0's range [0, 1]"),
    (["kappa0"], {"c0": (0.0, 1.0)}, "--bounds c0: not among the --free parameters"),
    (["vft_A"], {}, "start value nan"),
])
def test_bad_free_parameters_are_refused(names, bounds, message):
    with pytest.raises(ParameterError) as info:
        calibrate.free_parameters(truth_scenario(), names, bounds)
    assert message in str(info.value)


def test_write_and_read_back_the_data_format(tmp_path, data):
    path = tmp_path / "d.csv"
    calibrate.write_data(path, data)
    back = calibrate.load_data(path)
    assert back.comments == ["SYNTHETIC test data"]
    assert np.array_equal(back.strain, data.strain)
    for n in data.values:
        assert np.array_equal(np.isnan(back.values[n]), np.isnan(data.values[n]))
        ok = np.isfinite(data.values[n])
        assert np.array_equal(back.values[n][ok], data.values[n][ok])
        assert np.array_equal(back.sigma[n][ok], data.sigma[n][ok])


def test_cli_fit_writes_the_report_and_samples_the_posterior(cli, tmp_path, data):
    calibrate.write_data(tmp_path / "d.csv", data)
    args = ("fit", "d.csv", "--scenario", "homogeneous-fast", "--set", f"end_strain={END}",
            "--set", f"c0={TRUTH['c0']}", "--free", "kappa0", "--out", "fit", "--mcmc",
            "--walkers", "4", "--steps", "5", "--burn", "1")
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    assert "kappa0" in r.stdout and "correlation:" in r.stdout
    out = tmp_path / "fit"
    report = json.loads((out / "fit.json").read_text())
    k = report["parameters"]["kappa0"]
    assert abs(k["value"] - TRUTH["kappa0"]) <= 2 * k["stderr"] and k["start"] == 0.1
    assert report["identifiable"] and report["data_comments"] == ["SYNTHETIC test data"]
    assert report["posterior"]["samples"] == 4 * 4
    assert np.loadtxt(out / "posterior.csv", delimiter=",", skiprows=1).shape == (16,)
    for png in ("fit.png", "corner.png"):
        assert (out / png).stat().st_size > 10_000
    header = (out / "fit.csv").read_text().splitlines()[0]
    assert header == ("strain,stress,stress_model,stress_residual,grain_size,grain_size_model,"
                      "grain_size_residual")
    again = cli(*args[:-7])
    assert again.returncode == 2 and "exists; pass --force" in again.stderr


@pytest.mark.parametrize("extra, message", [
    (("--free", "kappa0,D0"), "not identifiable"),
    (("--free", "kappa0", "--bounds", "kappa0=0.5"), "--bounds 'kappa0=0.5': cannot read"),
    (("--free", "kappa0", "--weight", "volume_strain=2"), "--weight volume_strain: no column"),
    (("--free", "kappa0", "--sigma", "stress=1e5"), "--sigma stress: d.csv has a column stress_sigma"),
])
def test_cli_fit_bad_input_is_one_line_exit_2_and_no_output(cli, tmp_path, data, extra, message):
    calibrate.write_data(tmp_path / "d.csv", data)
    r = cli("fit", "d.csv", "--scenario", "homogeneous-fast", "--set", f"end_strain={END}",
            "--out", "fit", *extra)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "fit").exists() and not (tmp_path / ".fit.partial").exists()


def test_cli_fit_stopped_by_sigint_exits_130_and_keeps_nothing(tmp_path, data):
    import signal
    import subprocess

    from conftest import FEM_GOUGE
    calibrate.write_data(tmp_path / "d.csv", data)
    proc = subprocess.Popen([str(FEM_GOUGE), "fit", "d.csv", "--scenario", "homogeneous-fast",
                             "--set", f"end_strain={END}", "--free", "kappa0,c0", "--out", "fit"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().startswith("fit: 2 parameters")    # the fit has started
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "fit stopped by a signal after" in err and "nothing was written" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.csv"]
