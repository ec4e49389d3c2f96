"""fem_gouge.batch: a batch of runs gives what `fem-gouge run` gives for each option set, bitwise
(issue 14 item 1), in this process and in worker processes; bad sets are refused up front, a
failed run is reported in its result.  ~15 s on 2 cores (10 CLI runs, 10 + 10 batch runs)."""
import numpy as np
import pytest

from fem_gouge import cli, output, plots
from fem_gouge.batch import Batch
from fem_gouge.params import ParameterError

# ten option sets over the parameters a sensitivity study varies, one on another mesh
SETS = [{}, {"kappa0": 0.05}, {"c0": 0.02, "R0": 0.015}, {"chi_hat0": 0.11, "s0": 14e6},
        {"eps0": 1.2, "eps_Z": 0.4}, {"chibar": 0.05, "chip": 0.008}, {"k": 15.0},
        {"kappa0": 0.2, "gamma_G": 1.5, "E": 60e9}, {"D0": 2.0, "R0": 0.008},
        {"h_min": 4e-2, "kappa0": 0.15}]


def _cli(tmp_path, i, options):
    out = tmp_path / f"cli{i}"
    sets = [f"{k}={v!r}" for k, v in options.items()] + ["plots=false"]
    argv = ["run", "disorder-limited", "--out", str(out), "--quiet"]
    for s in sets:
        argv += ["--set", s]
    assert cli.main(argv) == 0
    return output.read_series(out / "series.csv"), plots.read_profiles(out / "profiles")


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    return [_cli(tmp, i, options) for i, options in enumerate(SETS)]


def _same(result, series, profiles):
    assert result.error == "" and set(result.series) == set(series)
    for c in series:
        assert np.array_equal(result.series[c], series[c]), c
    assert sorted(result.profiles) == sorted(profiles)
    for s, prof in profiles.items():
        for name, values in prof.items():
            assert np.array_equal(result.profiles[s][name], values), (s, name)


@pytest.mark.parametrize("jobs, sets", [(2, slice(None)), (1, slice(6, 10))])
def test_batch_equals_cli_runs(cli_runs, jobs, sets):
    """All ten in two worker processes; four (one on another mesh) in this process."""
    results = Batch("disorder-limited").map(SETS[sets], jobs=jobs)
    assert [r.options for r in results] == SETS[sets]
    for result, (series, profiles) in zip(results, cli_runs[sets]):
        _same(result, series, profiles)


def test_bad_option_set_is_refused_before_any_run():
    batch = Batch("disorder-limited")
    with pytest.raises(ParameterError, match=r"option set 1 .*kappa0 = 2.0: must be <= 1"):
        batch.map([{}, {"kappa0": 2.0}])


def test_failed_run_is_reported():
    result = Batch("disorder-limited").run({"fixed_dt": True, "newton_max_it": 1})
    assert result.series is None and "time integration failed" in result.error


@pytest.mark.parametrize("linear_solver", ["lu", "krylov"])
def test_runs_leave_no_petsc_options(linear_solver):
    """Each band solver's options leave PETSc's database (at most 512 entries): a batch of
    600 runs in one worker stopped at run ~510 with 'Number of options 512 < max number of
    options 512' before they did."""
    import gc

    from petsc4py import PETSc
    batch = Batch("disorder-limited", {"end_strain": 0.002, "linear_solver": linear_solver})
    before = set(PETSc.Options().getAll())
    for _ in range(3):
        assert batch.run({}).error == ""
    gc.collect()
    assert set(PETSc.Options().getAll()) == before
