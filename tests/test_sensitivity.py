"""fem_gouge.sensitivity and fem_gouge.observables: the Sobol' indices of the Ishigami function
(known in closed form) through the same sample -> indices path the band study uses, the sample's
prefix property the convergence check relies on, failed runs, the ranges file, the observables'
definitions and a tiny `fem-gouge sensitivity` end to end.  ~15 s."""
import csv
import json
import math

import numpy as np
import pytest

from fem_gouge import cli, observables, sensitivity
from fem_gouge.params import ParameterError
from fem_gouge.scenario import load

PI = math.pi
ISHIGAMI = {"x1": (-PI, PI), "x2": (-PI, PI), "x3": (-PI, PI)}
A, B = 7.0, 0.1
# closed form (Ishigami & Homma 1990; Sobol' & Levitan 1999): V = a^2/8 + b pi^4/5 +
# b^2 pi^8/18 + 1/2, V1 = (1 + b pi^4/5)^2 / 2, V2 = a^2/8, V13 = b^2 pi^8 (1/18 - 1/50)
V = A**2 / 8 + B * PI**4 / 5 + B**2 * PI**8 / 18 + 0.5
V1, V2, V13 = 0.5 * (1 + B * PI**4 / 5) ** 2, A**2 / 8, B**2 * PI**8 * (1 / 18 - 1 / 50)
S1_TRUE = np.array([V1, V2, 0.0]) / V
ST_TRUE = np.array([V1 + V13, V2, V13]) / V


def ishigami(X):
    return np.sin(X[:, 0]) + A * np.sin(X[:, 1]) ** 2 + B * X[:, 2] ** 4 * np.sin(X[:, 0])


def test_ishigami_indices():
    X = sensitivity.sample(ISHIGAMI, 1024, seed=1)
    assert X.shape == (1024 * 5, 3)
    rows = sensitivity.table(ISHIGAMI, {"y": ishigami(X)}, 1024, seed=1)
    S1 = np.array([r["S1"] for r in rows])
    ST = np.array([r["ST"] for r in rows])
    np.testing.assert_allclose(S1, S1_TRUE, atol=0.02)
    np.testing.assert_allclose(ST, ST_TRUE, atol=0.02)
    conf = np.array([r["ST_conf"] for r in rows])
    assert np.all(conf > 0) and np.all(conf < 0.1)


def test_sample_prefix_is_the_smaller_sample():
    """The convergence check analyses the first n (D + 2) rows as the sample of n."""
    big = sensitivity.sample(ISHIGAMI, 64, seed=3)
    for n in sensitivity.convergence_ns(64):
        np.testing.assert_array_equal(big[:n * 5], sensitivity.sample(ISHIGAMI, n, seed=3))
    assert sensitivity.convergence_ns(64) == [8, 16, 32, 64]


def test_failed_runs_drop_their_base_points():
    X = sensitivity.sample(ISHIGAMI, 1024, seed=1)
    Y = ishigami(X)
    Y[[7, 5 * 100 + 2, 5 * 500 + 4]] = np.nan        # three runs of three base points
    res = sensitivity.indices(ISHIGAMI, Y, seed=1)
    assert res["n"] == 1021
    np.testing.assert_allclose(res["ST"], ST_TRUE, atol=0.05)
    flat = sensitivity.indices(ISHIGAMI, np.full(len(X), 2.5))       # does not vary
    assert flat["n"] == 1024 and np.all(np.isnan(flat["ST"]))


def test_n_must_be_a_power_of_two():
    for n in (0, 2, 6, 100, True, 8.0):
        with pytest.raises(ParameterError, match="--n"):
            sensitivity.check_n(n)


def test_ranges(tmp_path):
    scn = load("disorder-limited")
    default = sensitivity.ranges(scn)
    assert list(default) == list(sensitivity.DEFAULT_RANGES)
    assert default["kappa0"] == pytest.approx((0.05, 0.2))
    assert default["chibar"] == pytest.approx((0.0495, 0.0605))
    path = tmp_path / "r.toml"
    for text, match in (('[ranges]\nkappa0 = [0.05, 0.2]\nG = [1e8, 2e8]\n', None),
                        ('[ranges]\nnope = [1, 2]\n', "not a numeric option"),
                        ('[ranges]\nR0 = [0.02, 0.01]\n', "lower < upper"),
                        ('[ranges]\nR0 = 0.01\n', r"\[lower, upper\]"),
                        ('[range]\nR0 = [1, 2]\n', "one table"),
                        ('[ranges]\nchi_hat0 = [0.1, 1.2]\n', "chi_hat0 = 1.2: must be < 1"),
                        ('[ranges\n', "not valid TOML")):
        path.write_text(text)
        if match is None:
            assert sensitivity.ranges(scn, path) == {"kappa0": (0.05, 0.2), "G": (1e8, 2e8)}
        else:
            with pytest.raises(ParameterError, match=match):
                sensitivity.ranges(scn, path)


def test_observables_definitions():
    strain = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    series = dict(strain=strain, stress=np.array([0.0, 10.0, 20.0, 16.0, 15.0, 14.0]),
                  a_center=np.array([6.0, 6.0, 5.0, 4.0, 3.0, 2.0]),
                  a_edge=np.array([6.0, 6.0, 6.0, 5.5, 5.0, 4.5]),
                  band_width=np.full(6, 0.3), comminuted_width=np.full(6, 0.4),
                  fracture_energy=np.array([0, 0, 0, 0, 0, 3.0]),
                  plastic_work=np.array([0, 0, 0, 0, 0, 100.0]),
                  compaction_work=np.array([0, 0, 0, 0, 0, -5e4]))
    scn = load("disorder-limited")
    obs = observables.from_series(series, scn)
    assert list(obs) == list(observables.OBSERVABLES)
    assert obs["peak_stress"] == 20.0 and obs["peak_strain"] == 0.2
    assert obs["steady_stress"] == 14.0 and obs["stress_drop"] == 6.0
    assert obs["a_center_0.3"] == 4.0 and obs["a_edge_0.5"] == 4.5
    assert obs["fracture_share"] == 0.03
    assert obs["compaction"] == pytest.approx(5e4 / 25e6)
    assert observables.at_strain(series, "a_center", 0.25) == pytest.approx(4.5)
    with pytest.raises(ParameterError, match="ends at strain 0.5"):
        observables.at_strain(series, "a_center", 0.6)


def test_cli_end_to_end(tmp_path):
    """Two parameters, N = 4: 16 band runs in this process; every file, every observable."""
    ranges = tmp_path / "r.toml"
    ranges.write_text("[ranges]\nR0 = [0.008, 0.012]\ns0 = [14e6, 16e6]\n")
    out = tmp_path / "sens"
    assert cli.main(["sensitivity", "--n", "4", "--ranges", str(ranges), "--jobs", "1",
                     "--set", "rtol=2e-3", "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader(open(out / "indices.csv")))
    assert [(r["observable"], r["parameter"]) for r in rows] == \
        [(o, p) for o in observables.OBSERVABLES for p in ("R0", "s0")]
    peak = {r["parameter"]: float(r["ST"]) for r in rows if r["observable"] == "peak_stress"}
    assert peak["s0"] > 0.5 > peak["R0"]          # the peak stress follows the yield stress
    samples = list(csv.DictReader(open(out / "samples.csv")))
    assert len(samples) == 16 and all(s["error"] == "" for s in samples)
    conv = list(csv.DictReader(open(out / "convergence.csv")))
    assert {r["n_base"] for r in conv} == {"4"}
    meta = json.loads((out / "sensitivity.json").read_text())
    assert meta["runs"] == 16 and meta["failed_runs"] == 0 and meta["n_base"] == 4
    assert (out / "heatmap.png").stat().st_size > 1000
    assert (out / "convergence.png").stat().st_size > 1000
