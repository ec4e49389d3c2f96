"""Global sensitivity of a band scenario's observables to its parameters (issue 14 item 2):
Sobol' indices with SALib, `fem-gouge sensitivity`.

    parameters: uniform on ranges (DEFAULT_RANGES around the scenario's values, or a ranges
                file) -> Saltelli's sample of N (D + 2) parameter sets (SALib.sample.sobol,
                scrambled Sobol' sequence, no second-order indices)
             -> fem_gouge.batch runs them -> fem_gouge.observables of each run
             -> first-order and total indices S1, ST with bootstrap confidence intervals
                (SALib.analyze.sobol: Jansen's / Saltelli's estimators, 95 %)

Files (DIR, claimed and published as a run's: fem_gouge.output): indices.csv (observable,
parameter, S1, S1_conf, ST, ST_conf, n), convergence.csv (the same from the first n base points,
n = N/8, N/4, N/2, N: Saltelli's sample of N begins with that of n, so no extra run is needed),
samples.csv (every parameter set with its observables and error), heatmap.png (parameters x
observables, S1 and ST), convergence.png and sensitivity.json (ranges, N, seed, time, failures).

A ranges file is TOML with one table:

    [ranges]
    kappa0 = [0.05, 0.2]        # any numeric option of the scenario: lower, upper bound
    R0 = [0.005, 0.02]

An observable that does not vary over the sample (e.g. a_edge where no grain at the edge ever
breaks) has no indices (NaN).  A run that fails (SolverError) leaves NaN observables; the
indices of an observable are then computed from the base points whose D + 2 runs all gave it
(how many were dropped is in sensitivity.json).
"""
from __future__ import annotations

import csv
import math
import numbers
import time
import tomllib
import warnings
from pathlib import Path

import numpy as np

from . import observables, output
from .params import ParameterError
from .sweep import check_jobs

# The default ranges: the scenario's own value times these factors (uniform between them).
# Rate-like constants the paper picked without measurement (kappa0, c0, R0) over a factor 2
# each way; the stress and volume scales (s0, eps0, eps_Z) and the steady compactivity
# (chi_hat0) over what keeps s0 < p, eps_Z < 1 and chibar + chip < chi_hat0; the initial state
# (chibar, chip, k) over +-10 %, +-50 % and a factor 2.  docs/sensitivity.md gives the values.
DEFAULT_RANGES = {"kappa0": (0.5, 2.0), "c0": (0.5, 2.0), "chi_hat0": (0.9, 1.1),
                  "s0": (0.8, 1.2), "eps0": (2 / 3, 4 / 3), "eps_Z": (0.6, 1.4),
                  "R0": (0.5, 2.0), "chibar": (0.9, 1.1), "chip": (0.5, 1.5), "k": (0.5, 2.0)}
DEFAULT_N = 64            # base points: 64 x 12 = 768 band runs: ~1 min at 12.6 runs/s (2 idle cores)
CONFIDENCE = 0.95
RESAMPLES = 100           # bootstrap resamples of the confidence intervals
MIN_N = 4


def ranges(scn, path=None) -> dict:
    """{parameter: (lo, hi)}: those of the ranges file at path, or DEFAULT_RANGES times the
    scenario's values.  Every bound is checked as an option of scn (ParameterError)."""
    options = scn.options()
    if path is None:
        out = {name: (lo * options[name], hi * options[name])
               for name, (lo, hi) in DEFAULT_RANGES.items()}
    else:
        try:
            data = tomllib.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(f"--ranges {path}: cannot read it ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError(f"--ranges {path}: not valid TOML: {exc}") from None
        table = data.get("ranges")
        if set(data) != {"ranges"} or not isinstance(table, dict) or not table:
            raise ParameterError(f"--ranges {path}: expected one table [ranges] of "
                                 "name = [lower, upper]")
        out = {}
        for name, bounds in table.items():
            if name not in options or isinstance(options[name], (bool, str, tuple)) \
                    or options[name] is None:
                raise ParameterError(f"--ranges {path}: {name!r} is not a numeric option of "
                                     f"{scn.name}")
            if not (isinstance(bounds, list) and len(bounds) == 2
                    and all(isinstance(b, numbers.Real) and not isinstance(b, bool)
                            and math.isfinite(b) for b in bounds) and bounds[0] < bounds[1]):
                raise ParameterError(f"--ranges {path}: {name} = {bounds!r}: expected "
                                     "[lower, upper], finite numbers, lower < upper")
            out[name] = (float(bounds[0]), float(bounds[1]))
    for name, (lo, hi) in out.items():
        for value in (lo, hi):
            try:
                scn.with_options(**{name: value})
            except ParameterError as exc:
                raise ParameterError(f"range of {name} [{lo:g}, {hi:g}]: {exc}") from None
    return out


def problem(bounds: dict) -> dict:
    """SALib's problem dict of {parameter: (lo, hi)}."""
    return {"num_vars": len(bounds), "names": list(bounds),
            "bounds": [list(b) for b in bounds.values()]}


def check_n(n) -> int:
    """The number of base points: a power of 2 (the Sobol' sequence's balance), at least MIN_N."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < MIN_N or n & (n - 1):
        raise ParameterError(f"--n {n!r}: give a power of 2 of at least {MIN_N} (base points "
                             "of the Sobol' sequence)")
    return int(n)


def sample(bounds: dict, n: int, seed: int = 0) -> np.ndarray:
    """Saltelli's sample of n base points: n (D + 2) rows of D parameters; the first m (D + 2)
    rows are the sample of m base points for every power of 2 m <= n."""
    from SALib.sample import sobol
    return sobol.sample(problem(bounds), check_n(n), calc_second_order=False, seed=seed)


def indices(bounds: dict, Y: np.ndarray, seed: int = 0) -> dict:
    """First-order and total Sobol' indices of the outputs Y (one per row of sample(bounds,
    n)) with bootstrap confidence half-widths: {"S1", "S1_conf", "ST", "ST_conf": arrays over
    the parameters, "n": base points used}.  Base points with a non-finite output in any of
    their D + 2 rows are dropped; NaN indices if fewer than 2 remain or Y does not vary."""
    from SALib.analyze import sobol
    D = len(bounds)
    Y = np.asarray(Y, dtype=float)
    if Y.ndim != 1 or Y.size % (D + 2):
        raise ValueError(f"{Y.size} outputs: not a Saltelli sample of {D} parameters")
    blocks = Y.reshape(-1, D + 2)
    blocks = blocks[np.all(np.isfinite(blocks), axis=1)]
    nan = np.full(D, np.nan)
    out = {"S1": nan, "S1_conf": nan, "ST": nan, "ST_conf": nan, "n": len(blocks)}
    if len(blocks) < 2 or np.ptp(blocks) <= 1e-12 * np.max(np.abs(blocks)):
        return out
    with warnings.catch_warnings():      # SALib 1.5 calls pandas.unique on a list
        warnings.simplefilter("ignore", FutureWarning)
        res = sobol.analyze(problem(bounds), blocks.ravel(), calc_second_order=False,
                            num_resamples=RESAMPLES, conf_level=CONFIDENCE, seed=seed)
    out.update({k: np.asarray(res[k], dtype=float) for k in ("S1", "S1_conf", "ST", "ST_conf")})
    return out


def convergence_ns(n: int) -> list[int]:
    """The base-point counts of the convergence check: n/8, n/4, n/2, n (those >= MIN_N)."""
    return [m for m in (n // 8, n // 4, n // 2, n) if m >= MIN_N]


def table(bounds: dict, values: dict, n: int, seed: int = 0) -> list[dict]:
    """Rows (observable, parameter, S1, S1_conf, ST, ST_conf, n) of the indices of each output
    in values ({name: outputs of the first n (D + 2) rows of the sample})."""
    D = len(bounds)
    rows = []
    for name, Y in values.items():
        res = indices(bounds, np.asarray(Y)[:n * (D + 2)], seed=seed)
        for j, p in enumerate(bounds):
            rows.append(dict(observable=name, parameter=p, S1=res["S1"][j],
                             S1_conf=res["S1_conf"][j], ST=res["ST"][j],
                             ST_conf=res["ST_conf"][j], n=res["n"]))
    return rows


COLUMNS = ("observable", "parameter", "S1", "S1_conf", "ST", "ST_conf", "n")


def _write_csv(path: Path, rows: list[dict], columns):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(columns))
        w.writeheader()
        for row in rows:
            w.writerow({c: repr(float(row[c])) if isinstance(row[c], (float, np.floating))
                        else row[c] for c in columns})


def study(scenario="disorder-limited", out="results/sensitivity", n: int = DEFAULT_N,
          ranges_file=None, overrides=None, jobs: int = 2, seed: int = 0, force=False,
          log=print) -> list[dict]:
    """Sample, run, analyse and write DIR (module docstring); returns the rows of indices.csv."""
    from .batch import Batch
    n = check_n(n)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ParameterError(f"--seed {seed!r}: give a whole number >= 0")
    check_jobs(jobs)
    batch = Batch(scenario, overrides)
    scn = batch.base
    if scn.dim != 1:
        raise ParameterError(f"sensitivity needs a band scenario; {scn.name!r} has kind "
                             f"{scn.kind!r}")
    for g in observables.GRAIN_STRAINS:
        if g > scn.loading.end_strain:
            raise ParameterError(f"sensitivity: the observables need strain {g:g}; "
                                 f"end_strain = {scn.loading.end_strain:g}")
    bounds = ranges(scn, ranges_file)
    X = sample(bounds, n, seed)
    sets = [dict(zip(bounds, map(float, x))) for x in X]
    t0 = time.perf_counter()
    with output.claim_new(Path(out), force).publishing() as stage:
        log(f"sensitivity {scn.name}: {len(sets)} band runs ({n} base points x "
            f"{len(bounds) + 2}) in {jobs} process(es)")
        logged = [0]

        def progress(i, total):               # about every tenth of the runs
            if i - logged[0] >= total / 10 or i == total:
                logged[0] = i
                log(f"  {i}/{total} runs, {time.perf_counter() - t0:.0f} s")

        results = batch.map(sets, jobs=jobs, reduce=_observables_and_error, log=progress)
        wall = time.perf_counter() - t0
        values = {name: np.array([r[0][name] for r in results]) for name in
                  observables.OBSERVABLES}
        errors = [r[1] for r in results]
        rows = table(bounds, values, n, seed)
        conv = [dict(row, n_base=m) for m in convergence_ns(n)
                for row in table(bounds, values, m, seed)]
        _write_csv(stage / "indices.csv", rows, COLUMNS)
        _write_csv(stage / "convergence.csv", conv, ("n_base",) + COLUMNS)
        sample_rows = [dict(**s, **{k: v[i] for k, v in values.items()}, error=errors[i])
                       for i, s in enumerate(sets)]
        _write_csv(stage / "samples.csv", sample_rows,
                   list(bounds) + list(observables.OBSERVABLES) + ["error"])
        from . import plots
        plots.sensitivity_heatmap(rows, list(bounds), list(observables.OBSERVABLES),
                                  stage / "heatmap.png", title=f"{scn.name}, N = {n}")
        plots.sensitivity_convergence(conv, list(bounds), list(observables.OBSERVABLES),
                                      stage / "convergence.png")
        failed = sum(1 for e in errors if e)
        output.write_json(stage / "sensitivity.json", {
            "scenario": scn.name, "options": scn.options(), "n_base": n, "runs": len(sets),
            "seed": seed, "ranges": {k: list(v) for k, v in bounds.items()},
            "failed_runs": failed, "jobs": jobs, "wall_time_s": wall,
            "runs_per_second": len(sets) / wall,
            "base_points_used": {name: indices_n for name, indices_n in
                                 ((r["observable"], r["n"]) for r in rows)},
            "versions": output.versions()})
    log(f"sensitivity: {len(sets)} runs in {wall:.0f} s ({len(sets) / wall:.1f} runs/s), "
        f"{failed} failed; indices in {Path(out) / 'indices.csv'}")
    return rows


def _observables_and_error(result):
    """(observables, error) of a batch run: what the workers send back."""
    return observables.compute(result), result.error
