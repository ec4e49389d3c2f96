"""Hard cases, slow versions (issue 4): both band scenarios on their default meshes to strain 0.5,
every accepted step checked by fem_gouge.verification.robustness.checked_run, and the mesh
dependence at large D0.

    .venv/bin/python benchmarks/hard_cases.py            # ~10 min on 2 cores
    .venv/bin/python benchmarks/hard_cases.py --quick    # the mesh study only on two meshes
    .venv/bin/python benchmarks/hard_cases.py --smoke    # one case, one mesh case on two meshes
    .venv/bin/python benchmarks/hard_cases.py --tables   # the tables of benchmarks/README.md

Each case either completes with chi > 0, 0 < a <= a0, a non-increasing at every node (to
round-off), finite fields and the first-law residual its prediction (robustness.check_first_law),
or stops with runner.SolverError naming
what failed and at which strain; the table says which.  Mesh dependence: for the options of
MESH_CASES the run is repeated on the meshes of MESHES, and the stress peak, a(0) and the band
width at strain 0.3 are compared with the finest mesh.  Writes results.json["hard_cases"] (or
--results; that key only) once every case has run: a case with violations, or a run of the mesh
study that stops, ends the script with status 1 and the results file as it was (a clean stop of
a hard case is one of its recorded outcomes).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from fem_gouge import output, runner, scenario
from fem_gouge.verification.robustness import checked_run, hard_cases

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (CaseFailed, check_injected, machine, now, options, parse,  # noqa: E402
                    read_results, run, write_results)

SCENARIOS = ("disorder-limited", "diffusion-limited")
END_STRAIN = 0.5
CASES = {"default": {}, **hard_cases(END_STRAIN, coarsest=0.5), "kappa0=0": dict(kappa0=0.0),
         "gdot=1e3, kappa0=1, chibar=0.09": dict(gdot=1e3, kappa0=1.0, chibar=0.09, chip=0.09 / 8)}
MESH_CASES = {"D0=1": dict(D0=1.0), "D0=1e3": dict(D0=1e3), "D0=1e5": dict(D0=1e5),
              "D0=1e5, kappa0=0": dict(D0=1e5, kappa0=0.0)}
MESHES = [(3.2e-2, 0.32), (1.6e-2, 0.16), (8e-3, 8e-2), (2e-3, 2e-2)]
SMOKE = dict(SCENARIOS=("disorder-limited",), CASES={"default": {}},
             MESH_CASES={"D0=1": dict(D0=1.0)}, MESHES=MESHES[:2])


def base(name, **options):
    return scenario.load(name).with_options(end_strain=END_STRAIN, profiles=(),
                                            output_strains=(0.3,), plots=False, **options)


def outcome_row(case, out) -> dict:
    return dict(case=case, **dataclasses.asdict(out))


def checked_case(name, case, opts) -> dict:
    """checked_run of one hard case; CaseFailed if it violates a check."""
    label = f"{name} {case}"
    check_injected(label)
    row = outcome_row(case, checked_run(base(name, **opts)))
    if row["violations"]:
        raise CaseFailed(f"{label}: violations {row['violations'][:3]}")
    return row


def mesh_study(name, meshes, log) -> dict:
    """Stress peak, a(0) and band width at strain 0.3 per mesh, relative to the finest mesh."""
    out = {}
    for case, opts in MESH_CASES.items():
        rows = []
        for h_min, h_max in meshes:
            scn = base(name, h_min=h_min, h_max=h_max, **opts)
            label = f"{name} {case} mesh {h_min:g}/{h_max:g}"
            check_injected(label)
            try:
                res = _values_at(scn)
            except runner.SolverError as exc:
                raise CaseFailed(f"{label}: {exc}") from exc
            rows.append(dict(h_min=h_min, h_max=h_max, **res))
        fine = rows[-1]
        for r in rows:
            for k in ("peak_stress", "a_center@0.3", "band_width@0.3"):
                r[f"rel_diff_{k}"] = abs(r[k] / fine[k] - 1) if fine[k] else float("nan")
        out[case] = rows
        log(f"  {name} {case}: " + "; ".join(
            f"{r['cells']} cells: peak {r['rel_diff_peak_stress']:.1e}, a "
            f"{r['rel_diff_a_center@0.3']:.1e}, width {r['rel_diff_band_width@0.3']:.1e}"
            for r in rows[:-1]))
    return out


def _values_at(scn) -> dict:
    problem = runner.build_problem(scn)
    series, _ = runner.simulate(scn, problem=problem)
    i = int(np.argmin(np.abs(series["strain"] - 0.3)))
    return dict(cells=problem.stats()["cells"], peak_stress=float(series["stress"].max()),
                **{f"{c}@0.3": float(series[c][i]) for c in ("a_center", "band_width")})


def _outcome(r: dict) -> str:
    if r["status"] != "complete":
        return f"{r['status']} at strain {r['end_strain']:.3g}: {r['message']}"
    f = r["final"]
    return (f"complete to {r['end_strain']:g}, {r['steps']} steps ({r['rejected']} rej.), peak "
            f"{r['peak_stress'] / 1e6:.2f} MPa, a(0) {f['a_center'] * 1e6:.2f} um; "
            + (f"violations: {r['violations'][:2]}" if r["violations"] else "no violations"))


def markdown_tables(entry: dict) -> str:
    """The hard-case and mesh-dependence tables of benchmarks/README.md."""
    names = list(entry["cases"])
    lines = ["| case | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    by_case = {}
    for name in names:
        for r in entry["cases"][name]:
            by_case.setdefault(r["case"], {})[name] = _outcome(r)
    for case, cols in by_case.items():
        lines.append(f"| {case} | " + " | ".join(cols.get(n, "") for n in names) + " |")
    lines += ["", "| scenario | case | cells | peak stress | a(0) at 0.3 | band width at 0.3 (m) | "
              "rel. diff. of width to finest |", "|---|---|---|---|---|---|---|"]
    for name, cases in entry["mesh_dependence"].items():
        for case, rows in cases.items():
            for r in rows:
                lines.append(f"| {name} | {case} | {r['cells']} | {r['peak_stress'] / 1e6:.4f} MPa | "
                             f"{r['a_center@0.3'] * 1e6:.3f} um | {r['band_width@0.3']:.4f} | "
                             f"{r['rel_diff_band_width@0.3']:.1e} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = options(argparse.ArgumentParser(description=__doc__.split("\n")[0]),
                 smoke="disorder-limited: the default case, and D0=1 on the two coarsest meshes")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--tables", action="store_true",
                    help="print the markdown tables of the stored results and exit")
    args = parse(ap, argv)
    if args.tables:
        print(markdown_tables(read_results(args.results)["hard_cases"]))
        return 0
    if args.smoke:
        globals().update(SMOKE)
    log = lambda msg: print(msg, flush=True)  # noqa: E731
    entry = {"cases": {}, "mesh_dependence": {}}
    meshes = MESHES[1:3] if args.quick else MESHES
    for name in SCENARIOS:
        rows = []
        if not args.quick:
            for case, opts in CASES.items():
                rows.append(checked_case(name, case, opts))
                r = rows[-1]
                log(f"{name} {case}: {r['status']} at strain {r['end_strain']:.4g}, {r['steps']} "
                    f"steps ({r['rejected']} rejected), {r['wall_s']:.1f} s"
                    f"{' ' + r['message'] if r['message'] else ''}")
        entry["cases"][name] = rows
        entry["mesh_dependence"][name] = mesh_study(name, meshes, log)
    entry.update(machine=machine(ranks=1), versions=output.versions(), quick=args.quick,
                 smoke=args.smoke, date=now())
    write_results(entry, args.results, key="hard_cases")
    log(f"wrote {args.results}; no case with violations")
    return 0


if __name__ == "__main__":
    sys.exit(run(main))
