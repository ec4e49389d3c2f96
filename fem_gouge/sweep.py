"""Regime map (beyond the paper): band runs over a grid of initial compactivity chibar and
strain rate gdot, with and without breakage, each classified from its own output.

Classification, at the end strain (docs/regimes.md):
  * homogeneous        the plastic strain rate exceeds half its maximum over more than
                       HOMOGENEOUS_FRACTION of the layer (the band has spread through it);
  * diffusion-limited  otherwise, if chi has equilibrated to chi_hat0 out to the edges
                       (chi(L) >= EQUILIBRATED * chi_hat0) or the grains at the edge have broken
                       (a(L) < EDGE_BROKEN * a0): no sharp boundary between band and surroundings;
  * disorder-limited   otherwise: a localized band with a sharp edge, undisturbed material outside.
"""
from __future__ import annotations

import csv
import itertools
import math
import numbers
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from . import output
from .logs import quiet_jit_logs
from .params import ParameterError
from .runner import SolverError, resolve, run

HOMOGENEOUS_FRACTION = 0.8
EQUILIBRATED = 0.9
EDGE_BROKEN = 0.9
REGIMES = ("homogeneous", "disorder-limited", "diffusion-limited", "failed")
COLUMNS = ("chibar", "gdot", "kappa0", "regime", "band_fraction", "chi_edge", "a_center",
           "a_edge", "peak_stress", "final_stress", "steps", "wall_time_s", "error")


@dataclass(frozen=True)
class Case:
    chibar: float
    gdot: float
    kappa0: float

    @property
    def name(self) -> str:
        return f"chibar={self.chibar:g}_gdot={self.gdot:g}_kappa0={self.kappa0:g}"


def classify(scn, series: dict, chi_edge: float) -> str:
    """The regime of a finished band run (module docstring)."""
    band_fraction = series["band_width"][-1] / (2.0 * scn.mesh.L)
    if band_fraction > HOMOGENEOUS_FRACTION:
        return "homogeneous"
    if chi_edge >= EQUILIBRATED * scn.params.chi_hat0 or \
            series["a_edge"][-1] < EDGE_BROKEN * scn.params.a0:
        return "diffusion-limited"
    return "disorder-limited"


def _run_case(base, overrides: dict, chip_ratio: float, case: Case, out: Path) -> dict:
    """One sweep point, in its own process (serial dolfinx on COMM_SELF)."""
    from mpi4py import MPI
    opts = _case_options(overrides, chip_ratio, case)
    row = dict(chibar=case.chibar, gdot=case.gdot, kappa0=case.kappa0, error="")
    t0 = time.perf_counter()
    try:
        result = run(base, out=out, overrides=opts, quiet=True, comm=MPI.COMM_SELF)
    except SolverError as exc:
        return dict(row, regime="failed", error=str(exc), wall_time_s=time.perf_counter() - t0)
    s, scn = result.series, result.scenario
    prof = _read_last_profile(out, scn.loading.end_strain)
    chi_edge = float(min(prof["chi"][0], prof["chi"][-1]))
    return dict(row, regime=classify(scn, s, chi_edge),
                band_fraction=s["band_width"][-1] / (2 * scn.mesh.L), chi_edge=chi_edge,
                a_center=s["a_center"][-1], a_edge=s["a_edge"][-1],
                peak_stress=float(np.max(s["stress"])), final_stress=s["stress"][-1],
                steps=result.summary["solver"]["steps"],
                wall_time_s=time.perf_counter() - t0)


def _case_options(overrides: dict, chip_ratio: float, case: Case) -> dict:
    return dict(overrides, chibar=case.chibar, chip=case.chibar * chip_ratio, gdot=case.gdot,
                kappa0=case.kappa0, plots=False)


def _read_last_profile(out: Path, end: float) -> dict:
    from .plots import read_profiles
    profiles = read_profiles(out / "profiles")
    return profiles[min(profiles, key=lambda s: abs(s - end))]


MAX_JOBS = 256      # each worker holds its own dolfinx and JIT cache (~0.3 GB)


def check_jobs(jobs) -> int:
    """The number of worker processes, validated: an integer in [1, MAX_JOBS]."""
    if isinstance(jobs, bool) or not isinstance(jobs, numbers.Integral) \
            or not 1 <= jobs <= MAX_JOBS:
        raise ParameterError(f"--jobs {jobs!r}: give a whole number of worker processes from 1 "
                             f"to {MAX_JOBS}")
    return int(jobs)


def sweep(base: str, chibars, gdots, kappa0s=(0.1, 0.0), out="results/sweep", overrides=None,
          chip_ratio=0.125, jobs=2, force=False, log=print, verbose=False) -> list[dict]:
    """Run the grid chibars x gdots x kappa0s in `jobs` processes; write DIR/sweep.csv,
    DIR/regime_map.png and every run's outputs in DIR/runs/<case>/.  Every case is validated
    before anything runs.  verbose: let the workers' FFCx JIT log lines through
    (fem_gouge.logs)."""
    overrides = dict(overrides or {})
    jobs = check_jobs(jobs)
    for values, name in ((chibars, "chibar"), (gdots, "gdot"), (kappa0s, "kappa0")):
        if not values or not all(isinstance(v, numbers.Real) and not isinstance(v, bool)
                                 and (v > 0 or name == "kappa0" and v == 0) for v in values):
            raise ParameterError(f"--{name}: give one or more "
                                 f"{'values >= 0' if name == 'kappa0' else 'positive values'}")
    if not (isinstance(chip_ratio, numbers.Real) and math.isfinite(chip_ratio)
            and chip_ratio >= 0):
        raise ParameterError(f"--chip-ratio {chip_ratio!r}: give a finite number >= 0 "
                             "(chip = ratio x chibar)")
    scn = resolve(base, overrides)
    if scn.dim != 1:
        raise ParameterError(f"sweep needs a band scenario; {base!r} has kind {scn.kind!r}")
    end = scn.loading.end_strain
    overrides.update(profiles=(end,))
    unique = lambda values: list(dict.fromkeys(float(v) for v in values))  # noqa: E731
    cases = [Case(c, g, k) for c, g, k in itertools.product(unique(chibars), unique(gdots),
                                                             unique(kappa0s))]
    names = {}
    for case in cases:
        other = names.setdefault(case.name, case)
        if other != case:
            raise ParameterError(f"sweep cases {other.chibar!r}, {other.gdot!r} and {case.chibar!r}, "
                                 f"{case.gdot!r} (chibar, gdot) would share the directory "
                                 f"runs/{case.name}; give values that differ in 6 digits")
        try:
            scn.with_options(**_case_options(overrides, chip_ratio, case))
        except ParameterError as exc:
            raise ParameterError(f"sweep case {case.name}: {exc}") from None
    out = Path(out)
    rows = []
    with output.claim_new(out, force).publishing() as stage:
        with ProcessPoolExecutor(max_workers=min(jobs, len(cases)), mp_context=get_context("spawn"),
                                 initializer=quiet_jit_logs, initargs=(verbose,)) as pool:
            futures = [pool.submit(_run_case, base, overrides, chip_ratio, case,
                                   stage / "runs" / case.name) for case in cases]
            for i, future in enumerate(futures, start=1):
                row = future.result()
                rows.append(row)
                log(f"sweep {i}/{len(cases)}: chibar {row['chibar']:g}, gdot {row['gdot']:g}/s, "
                    f"kappa0 {row['kappa0']:g}: {row['regime']} ({row['wall_time_s']:.0f} s)")
        with open(stage / "sweep.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=COLUMNS)
            w.writeheader()
            for row in rows:
                w.writerow({c: row.get(c, "") for c in COLUMNS})
        from .plots import regime_map
        regime_map(rows, stage / "regime_map.png", base=scn)
    return rows
