"""Calibration round trips (issue 14, item 4): data made by the model with known parameters plus
Gaussian noise of known size are fitted back by fem_gouge.calibrate.fit, 20 seeded trials.

    .venv/bin/python benchmarks/fit_roundtrip.py           # ~10 min on 2 cores under load: 20 trials
    .venv/bin/python benchmarks/fit_roundtrip.py --smoke   # 2 trials of one parameter (~10 s)

Each trial: homogeneous-fast to strain 0.6 with TRUTH, at 121 strains, noise (seed = the trial's
number) stress +-0.2 MPa, grain size +-3 % at every 10th strain, volume strain +-2e-4, the
uncertainties given in the data (absolute); the fit starts from START.  Coverage: how often the
true value lies within fitted +- 2 reported standard errors, per parameter and for all
parameters of a trial at once (for exact Gaussian errors 95.4 % per parameter; the issue's
criterion is at least 90 % of the trials, per parameter).  Writes results.json["fit_roundtrip"]
(or --results; that key only); a trial whose fit raises (FitError, a model that fails) is a
failed case: status 1, nothing written.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from fem_gouge import calibrate, output, runner

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (CaseFailed, check_injected, machine, now, options, parse,  # noqa: E402
                    run, write_results)

SCENARIO, END, POINTS = "homogeneous-fast", 0.6, 121
TRUTH = {"kappa0": 0.15, "c0": 0.012, "chi_hat0": 0.125}
START = {"kappa0": 0.1, "c0": 0.01, "chi_hat0": 0.115}
NOISE = {"stress": 0.2e6, "grain_size": "3%", "volume_strain": 2e-4}
EVERY = {"grain_size": 10}
TRIALS = 20
REQUIRED = 0.9
SMOKE = dict(TRUTH={"kappa0": 0.15}, START={"kappa0": 0.1}, TRIALS=2, POINTS=61)


def trial(seed: int) -> dict:
    label = f"trial {seed}"
    check_injected(label)
    truth = runner.resolve(SCENARIO, {"end_strain": END, **TRUTH})
    data = calibrate.synthetic_data(truth, np.linspace(0.0, END, POINTS), NOISE, seed, EVERY)
    t0 = time.perf_counter()
    try:
        result = calibrate.fit(truth.with_options(**START), data, list(TRUTH))
    except calibrate.FitError as exc:
        raise CaseFailed(f"{label}: {exc}") from exc
    wall = time.perf_counter() - t0
    z = {n: float((v - TRUTH[n]) / e) for n, v, e in zip(result.names, result.values,
                                                          result.stderr)}
    return dict(seed=seed, values=dict(zip(result.names, map(float, result.values))),
                stderr=dict(zip(result.names, map(float, result.stderr))), z=z,
                covered={n: abs(x) <= 2.0 for n, x in z.items()},
                chi2_per_dof=result.chi2 / result.dof, model_runs=result.evaluations,
                wall_s=wall, identifiable=not result.not_identifiable)


def main(argv=None) -> int:
    ap = options(argparse.ArgumentParser(description=__doc__.split("\n")[0]),
                 smoke="2 trials fitting kappa0 alone, 61 strains")
    args = parse(ap, argv)
    if args.smoke:
        globals().update(SMOKE)
    rows = []
    for seed in range(TRIALS):
        rows.append(trial(seed))
        r = rows[-1]
        print(f"trial {seed:2d}: " + ", ".join(f"{n} {r['values'][n]:.5g} +- {r['stderr'][n]:.2g}"
                                               f" (z {r['z'][n]:+.2f})" for n in TRUTH)
              + f"; chi2/dof {r['chi2_per_dof']:.3f}, {r['model_runs']} runs, {r['wall_s']:.1f} s",
              flush=True)
    per_parameter = {n: sum(r["covered"][n] for r in rows) for n in TRUTH}
    all_covered = sum(all(r["covered"].values()) for r in rows)
    entry = dict(scenario=SCENARIO, end_strain=END, points=POINTS, truth=TRUTH, start=START,
                 noise=NOISE, every=EVERY, trials=rows, covered_per_parameter=per_parameter,
                 covered_all_parameters=all_covered, required_fraction=REQUIRED,
                 meets_requirement=all(c >= REQUIRED * TRIALS for c in per_parameter.values()),
                 median_wall_s=float(np.median([r["wall_s"] for r in rows])),
                 machine=machine(ranks=1), versions=output.versions(), smoke=args.smoke,
                 date=now())
    write_results(entry, args.results, key="fit_roundtrip")
    print("within 2 standard errors: " + ", ".join(f"{n} {c}/{TRIALS}"
                                                   for n, c in per_parameter.items())
          + f"; all parameters of a trial {all_covered}/{TRIALS}; "
          f"{'meets' if entry['meets_requirement'] else 'FAILS'} the {REQUIRED:.0%} requirement; "
          f"wrote {args.results}")
    return 0


if __name__ == "__main__":
    sys.exit(run(main))
