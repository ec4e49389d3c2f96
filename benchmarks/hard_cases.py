"""Hard cases, slow versions (issue 4): both band scenarios on their default meshes to strain 0.5,
every accepted step checked by fem_gouge.verification.robustness.checked_run, and the mesh
dependence at large D0.

    .venv/bin/python benchmarks/hard_cases.py            # ~10 min on 2 cores
    .venv/bin/python benchmarks/hard_cases.py --quick    # the mesh study only on two meshes
    .venv/bin/python benchmarks/hard_cases.py --tables   # the tables of benchmarks/README.md

Each case either completes with chi > 0, 0 < a <= a0, a non-increasing at every node (to
round-off), finite fields and the first law closed, or stops with runner.SolverError naming
what failed and at which strain; the table says which.  Mesh dependence: for the options of
MESH_CASES the run is repeated on the meshes of MESHES, and the stress peak, a(0) and the band
width at strain 0.3 are compared with the finest mesh.  Writes results.json["hard_cases"] (that
key only).
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import sys
from pathlib import Path

import numpy as np

from fem_gouge import output, scenario
from fem_gouge.verification.robustness import checked_run, hard_cases

sys.path.insert(0, str(Path(__file__).resolve().parent))
from work_precision import RESULTS, machine, write_results  # noqa: E402

SCENARIOS = ("disorder-limited", "diffusion-limited")
END_STRAIN = 0.5
CASES = {"default": {}, **hard_cases(END_STRAIN, coarsest=0.5), "kappa0=0": dict(kappa0=0.0),
         "gdot=1e3, kappa0=1, chibar=0.09": dict(gdot=1e3, kappa0=1.0, chibar=0.09, chip=0.09 / 8)}
MESH_CASES = {"D0=1": dict(D0=1.0), "D0=1e3": dict(D0=1e3), "D0=1e5": dict(D0=1e5),
              "D0=1e5, kappa0=0": dict(D0=1e5, kappa0=0.0)}
MESHES = [(3.2e-2, 0.32), (1.6e-2, 0.16), (8e-3, 8e-2), (2e-3, 2e-2)]


def base(name, **options):
    return scenario.load(name).with_options(end_strain=END_STRAIN, profiles=(),
                                            output_strains=(0.3,), plots=False, **options)


def outcome_row(case, out) -> dict:
    return dict(case=case, **dataclasses.asdict(out))


def mesh_study(name, meshes, log) -> dict:
    """Stress peak, a(0) and band width at strain 0.3 per mesh, relative to the finest mesh."""
    out = {}
    for case, opts in MESH_CASES.items():
        rows = []
        for h_min, h_max in meshes:
            scn = base(name, h_min=h_min, h_max=h_max, **opts)
            res = _values_at(scn)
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
    from fem_gouge import runner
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
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--tables", action="store_true",
                    help="print the markdown tables of the stored results and exit")
    args = ap.parse_args(argv)
    if args.tables:
        import json
        print(markdown_tables(json.loads(args.out.read_text())["hard_cases"]))
        return 0
    log = lambda msg: print(msg, flush=True)
    entry = {"cases": {}, "mesh_dependence": {}}
    meshes = MESHES[1:3] if args.quick else MESHES
    for name in SCENARIOS:
        rows = []
        if not args.quick:
            for case, opts in CASES.items():
                out = checked_run(base(name, **opts))
                rows.append(outcome_row(case, out))
                log(f"{name} {case}: {out.status} at strain {out.end_strain:.4g}, {out.steps} "
                    f"steps ({out.rejected} rejected), {out.wall_s:.1f} s, violations "
                    f"{out.violations[:2]}{' ' + out.message if out.message else ''}")
        entry["cases"][name] = rows
        entry["mesh_dependence"][name] = mesh_study(name, meshes, log)
    entry.update(machine=machine(), versions=output.versions(), quick=args.quick,
                 date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
    write_results(entry, args.out, key="hard_cases")
    bad = [(n, r["case"]) for n, rows in entry["cases"].items() for r in rows if r["violations"]]
    log(f"wrote {args.out}; cases with violations: {bad or 'none'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
